"""The layers: rig_daq imports plc_sim only where it composes the simulated rig (rig_daq/rig/
simulated.py); plc_sim depends on the drivers' wire maps and the thermal model, not on the product
(but for plc_sim.synth, which writes with the product's run-folder writer); and no import circle
runs among the product's modules."""

import ast
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _imports(path: pathlib.Path) -> list[str]:
    """Every module ``path`` imports, at the top, in a function or under TYPE_CHECKING, relative ones resolved."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    if path.name != "__init__.py":
        package = package.rsplit(".", 1)[0]
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            names.append(base)
            names += [f"{base}.{a.name}" for a in node.names]   # `from pkg import module`
    return names


def _modules(top: str) -> dict[str, pathlib.Path]:
    out = {}
    for path in (ROOT / top).rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def test_rig_daq_imports_plc_sim_only_where_it_composes_the_simulated_rig():
    offenders = sorted(str(path.relative_to(ROOT)) for name, path in _modules("rig_daq").items()
                       if name != "rig_daq.rig.simulated"
                       and any(n == "plc_sim" or n.startswith("plc_sim.") for n in _imports(path)))
    assert offenders == []


# plc_sim.synth writes run folders with the product's own writer, so the two formats cannot disagree
SYNTH_USES = ("rig_daq.runfolder", "rig_daq.schema", "rig_daq.config")


def test_plc_sim_depends_on_the_wires_and_the_thermal_model_only():
    def allowed(path: pathlib.Path, n: str) -> bool:
        if n == "rig_daq.thermal" or n.startswith("rig_daq.thermal."):
            return True
        return path.name == "synth.py" and any(n == u or n.startswith(u + ".") for u in SYNTH_USES)

    offenders = sorted(f"{path.relative_to(ROOT)}: {n}" for path in (ROOT / "plc_sim").rglob("*.py")
                       for n in _imports(path) if n.split(".")[0] == "rig_daq" and not allowed(path, n))
    assert offenders == []


def test_no_import_circle_among_the_products_modules():
    modules = _modules("rig_daq")
    graph = {name: {n for n in _imports(path) if n in modules and n != name} for name, path in modules.items()}
    done, circles = set(), []

    def visit(name: str, trail: list[str]) -> None:
        if name in trail:
            circles.append(" → ".join(trail[trail.index(name):] + [name]))
            return
        if name in done:
            return
        for n in sorted(graph[name]):
            visit(n, trail + [name])
        done.add(name)

    for name in sorted(graph):
        visit(name, [])
    assert circles == []


def test_the_product_loads_without_the_simulator():
    code = ("import sys, rig_daq.protocol, rig_daq.acquisition, rig_daq.runfolder, rig_daq.service.app, "
            "rig_daq.analysis, rig_daq.rig.lab, rig_daq.cli.main, rig_daq.schema, rig_daq.config; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'plc_sim'))")
    assert printed_by_a_fresh_process(code) == "[]"


def test_the_cli_starts_without_the_heavy_libraries():
    """`rig-daq status` answers at once: building the command line loads no numerical, plotting, bus
    or web library (each command loads its own when it runs), and the test's path still loads the
    thermal model before a test starts, never at its first prediction; a prediction needs no scipy
    (0.7 s of import in every test's process otherwise)."""
    heavy = ("scipy", "pandas", "matplotlib", "numpy", "can", "asammdf", "pyarrow", "duckdb", "numba", "dask",
             "fastapi", "uvicorn", "httpx", "rich", "PIL")
    code = f"import sys, rig_daq.cli.main; print(sorted({{m.split('.')[0] for m in sys.modules}} & set({heavy!r})))"
    assert printed_by_a_fresh_process(code) == "[]"
    code = ("import sys, rig_daq.protocol; from rig_daq.prediction import Predictor; "
            "print('rig_daq.thermal.network' in sys.modules); "
            "p = Predictor('dual-cfrp', {'shoe': 300.0, 'tyre': 80.0}).predict(None, 4000.0, 4 * 3600.0); "
            "print(p['limit'], 'scipy' in sys.modules)")
    assert printed_by_a_fresh_process(code).split() == ["True", "brake", "False"]


def test_the_simulators_plant_loads_no_pandas_or_scipy():
    """Every simulated test starts a scan loop's process, which builds the plant (its driveline
    slope from the thermal model): pandas or scipy there would be 0.5 s or more at each start."""
    code = ("import sys; from plc_sim.rig import SimOptions; "
            "[SimOptions(wheel=w, plant=p).new_plant() for w in ('dual-steel', 'dual-cfrp') "
            "for p in ('lumped', 'physical')]; "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'pandas', 'scipy'}))")
    assert printed_by_a_fresh_process(code) == "[]"


def test_a_fit_loads_no_scipy_signal():
    """Every process that fits (analyze, a campaign's workers, a plan's fit) steps the models'
    recurrences in numpy (rig_daq.thermal.recurrence): scipy.signal and the scipy.stats it
    imports would be ~1.5 s more at each start."""
    code = ("import sys, numpy as np; from rig_daq.analysis.report import fit_max_tyre; "
            "from rig_daq.thermal import wheel_model; t = np.arange(0.0, 8 * 3600 + 1); "
            "m = wheel_model('dual-steel'); m.simulate_array(t, np.full(t.size, 2500.0)); "
            "m.simulate_array(np.cumsum(np.full(20000, 1.5) + (np.arange(20000) % 3)), 2500.0 + np.zeros(20000)); "
            "g = t[::30]; fit_max_tyre(g, 20 * (1 - np.exp(-g / 3000)), np.full(g.size, 2500.0)); "
            "print(sorted(m for m in sys.modules if m.split('.')[:2] in (['scipy', 'signal'], ['scipy', 'stats'])))")
    assert printed_by_a_fresh_process(code) == "[]"


def test_a_least_squares_fit_loads_no_numba(tmp_path):
    """`rig-daq analyze` by least squares (its default), a plan's fit: numba is ~1 s of import that only
    the annealing cost needs (rig_daq.analysis.fastcost, imported where an anneal starts)."""
    code = ("import sys; from rig_testdata.synth import synthesize_run; "
            "from rig_daq.analysis.fit import Problem, fit_lsq; "
            "from rig_daq.analysis.runs import load_run, power_average; "
            "import rig_daq.analysis.campaign, rig_daq.analysis.report; "
            f"f = synthesize_run({str(tmp_path)!r}, 'dual-steel', 2000, seed=1); "
            "fit_lsq(Problem(power_average([load_run(f)]))); print('numba' in sys.modules)")
    assert printed_by_a_fresh_process(code) == "False"


def printed_by_a_fresh_process(code: str) -> str:
    """What ``python -c code`` prints, run from the repository in a new interpreter (nothing imported yet)."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_readme_shows_the_safety_table_and_every_drill():
    from plc_sim.drills import DRILLS
    from rig_daq.config import ProtocolConfig
    from rig_daq.protocol.request import Limits
    from rig_daq.protocol.safety import safety_table, table_markdown

    readme = (ROOT / "README.md").read_text()
    p = ProtocolConfig()
    assert table_markdown(safety_table(p, Limits(p.brake_limit_c, p.tyre_limit_c, False, None), 30.0)) in readme
    for kind, (what, _) in DRILLS.items():
        assert f"| `{kind}` | {what} |" in readme
