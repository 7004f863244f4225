"""Detectors of tampered forecasts an operator can run: chi-square, CUSUM, consistency.

`base` holds the `Detector` interface and the quadratic (chi-square) detectors,
`cusum` Page's CUSUM, `consistency` the check against an independent forecaster,
and `_residuals` the Gaussian model of honest forecast errors they test against.
The public names are exported by `battery_adv_env.defenses`.
"""
