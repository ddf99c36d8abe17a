"""Every benchmark script still imports: a kernel function renamed or removed, or a module
moved, that a script imports at its top level shows here, not months later when somebody runs
the benchmark (bench_memory_floor.py rotted that way). What a script uses only inside main()
is not seen."""

import importlib.util
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"
SCRIPTS = sorted(p for p in BENCH.glob("*.py") if not p.name.startswith("_"))


@pytest.mark.parametrize("path", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_benchmark_imports_and_prints_cpu_model(path, monkeypatch):
    # the scripts run as `python benchmarks/X.py`: their folder is first on sys.path
    monkeypatch.syspath_prepend(str(BENCH))
    loaded = set(sys.modules)
    spec = importlib.util.spec_from_file_location(f"_bench_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)  # top level only: the scripts run under __main__
    finally:  # the benchmark modules it imported (bench_engine, _host, ...) leave with it
        for name in set(sys.modules) - loaded:
            origin = getattr(sys.modules[name], "__file__", None) or ""
            if name == spec.name or Path(origin).parent == BENCH:
                del sys.modules[name]
    assert callable(getattr(module, "main", None)), f"{path.name} has no main()"
    # a speed table carries the host's CPU model (hosts of one machine type differ)
    text = path.read_text()
    if "median_tables" not in path.name:  # reads other tables, measures nothing
        assert "cpu_model()" in text, f"{path.name} prints no CPU model"
