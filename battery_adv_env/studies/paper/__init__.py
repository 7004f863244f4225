"""The paper's experiments (Sec. IV): its protocol as a preset, the runner, figures and reports."""
