"""The benchmark package: its registry, argument checks, timing helper and the old module paths."""

import importlib
import types

import pytest

from battery_adv_env.bench import BENCHMARKS, format_rows, run_benchmarks, select_benchmarks, timing
from battery_adv_env.bench.timing import median_ms
from battery_adv_env.cli.main import main


def status_and_error(argv, capsys):
    """Run ``battery-adv ARGV``; return the exit status and the one stderr line."""
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if not line.startswith("usage:") and line.strip()]
    return status, lines


def test_registry_entries_resolve_to_benchmark_functions():
    assert len(BENCHMARKS) == len(set(BENCHMARKS))
    for module_name, func_name in BENCHMARKS:
        assert module_name.startswith("battery_adv_env.bench.")
        module = importlib.import_module(module_name)
        assert func_name in module.__all__
        assert callable(getattr(module, func_name))


def test_select_benchmarks():
    assert select_benchmarks(None) == BENCHMARKS
    assert select_benchmarks("") == BENCHMARKS
    assert select_benchmarks("cost_attack") == [
        ("battery_adv_env.bench.attacks", "bench_cost_attack")
    ]
    assert [f for _, f in select_benchmarks("attack")] == [
        "bench_cost_attack",
        "bench_gradient_attack",
    ]


@pytest.mark.parametrize(
    ("repeats", "error", "pattern"),
    [
        (0, ValueError, r"`repeats` must be >= 1, got 0"),
        (-1, ValueError, r"`repeats` must be >= 1, got -1"),
        (1.5, TypeError, r"`repeats` must be an integer, got 1.5"),
        (True, TypeError, r"`repeats` must be an integer, got True"),
        ("3", TypeError, r"`repeats` must be an integer, got '3'"),
    ],
)
def test_run_benchmarks_bad_repeats(repeats, error, pattern):
    with pytest.raises(error, match=pattern):
        run_benchmarks(only="bench_cost_attack", repeats=repeats)


def test_run_benchmarks_only_matching_nothing():
    with pytest.raises(ValueError, match=r"`only` \(--only\) 'nothing' matches no benchmark"):
        run_benchmarks(only="nothing", repeats=1)
    with pytest.raises(TypeError, match=r"`only` \(--only\) must be a string or None, got 3"):
        run_benchmarks(only=3)


def test_cli_only_matching_nothing_is_one_line(capsys):
    status, lines = status_and_error(["bench", "--only", "nothing"], capsys)
    assert status == 2
    assert len(lines) == 1
    assert lines[0].startswith("battery-adv bench: error: ")
    assert "--only" in lines[0]
    assert "bench_cost_attack" in lines[0]  # the names to choose from
    assert "Traceback" not in lines[0]


@pytest.mark.parametrize("value", ["0", "-1", "x"])
def test_cli_bad_repeats_is_one_line(capsys, value):
    status, lines = status_and_error(["bench", "--repeats", value], capsys)
    assert status == 2
    assert len(lines) == 1
    assert "--repeats" in lines[0]
    assert repr(value) in lines[0] or f"got {value}" in lines[0]


def fake_clock(monkeypatch, durations_s):
    """Make every ``fn()`` call last the next of ``durations_s`` on a fake perf_counter."""
    now = [0.0]
    monkeypatch.setattr(timing, "time", types.SimpleNamespace(perf_counter=lambda: now[0]))
    pending = iter(durations_s)

    def fn():
        now[0] += next(pending)

    return fn


def test_median_ms_is_the_median_of_the_timed_calls(monkeypatch):
    # two warm-up calls (100 s each, not timed), then 5, 1, 3 ms: the median is 3 ms
    fn = fake_clock(monkeypatch, [100.0, 100.0, 0.005, 0.001, 0.003])
    assert median_ms(fn, repeats=3, warmup=2) == pytest.approx(3.0)
    fn = fake_clock(monkeypatch, [0.002, 0.004])
    assert median_ms(fn, repeats=2, warmup=0) == pytest.approx(3.0)


@pytest.mark.parametrize(
    ("kwargs", "error", "pattern"),
    [
        ({"repeats": 0}, ValueError, r"`repeats` must be >= 1, got 0"),
        ({"repeats": -2}, ValueError, r"`repeats` must be >= 1, got -2"),
        ({"repeats": 2.0}, TypeError, r"`repeats` must be an integer, got 2.0"),
        ({"repeats": 1, "warmup": -1}, ValueError, r"`warmup` must be >= 0, got -1"),
    ],
)
def test_median_ms_bad_arguments(kwargs, error, pattern):
    calls = []
    with pytest.raises(error, match=pattern):
        median_ms(lambda: calls.append(1), **kwargs)
    assert calls == []  # checked before anything runs


def test_format_rows_without_reference():
    rows = [{"name": "only ours", "ours_ms": 2.5, "reference": "-", "reference_ms": None}]
    lines = format_rows(rows).splitlines()
    assert lines[2] == "| benchmark | ours (ms) | reference | reference (ms) | ratio | notes |"
    assert lines[-1] == "| only ours | 2.5000 | - | - | - |  |"


def test_format_rows_prints_the_notes_it_knows():
    row = {"name": "r", "ours_ms": 1.0, "reference": "-", "reference_ms": None}
    row |= {"tightness": 0.25, "max_rel_diff": 3e-8, "unknown_key": 7}
    notes = format_rows([row]).splitlines()[-1].split("|")[-2].strip()
    assert notes == "tightness (best attack / certificate) 0.250; max rel. diff in u 3.0e-08"


def test_the_opt_in_benchmarks_run_only_when_named():
    from battery_adv_env.bench import OPT_IN_BENCHMARKS

    everything = select_benchmarks(None)
    for entry in OPT_IN_BENCHMARKS:
        assert entry not in everything
        assert select_benchmarks(entry[1]) == [entry]
