"""rig_daq proper knows nothing of its test double: plc_sim is picked only by the CLI and the
service for --sim (and the benches and tests)."""

import ast
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_rig_daq_imports_plc_sim_only_in_the_cli_and_the_service():
    offenders = []
    for path in (ROOT / "rig_daq").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            if any(n == "plc_sim" or n.startswith("plc_sim.") for n in names):
                where = path.relative_to(ROOT).parts
                if where[1] not in ("cli", "service"):
                    offenders.append(str(path.relative_to(ROOT)))
    assert offenders == []


def test_the_product_loads_without_the_simulator():
    code = ("import sys, rig_daq.protocol, rig_daq.acquisition, rig_daq.runfolder, rig_daq.service.app, "
            "rig_daq.analysis; print(sorted(m for m in sys.modules if m.split('.')[0] == 'plc_sim'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_readme_shows_the_safety_table_and_every_drill():
    from drivers.config import ProtocolConfig
    from plc_sim.drills import DRILLS
    from rig_daq.protocol.request import Limits
    from rig_daq.protocol.safety import safety_table, table_markdown

    readme = (ROOT / "README.md").read_text()
    p = ProtocolConfig()
    assert table_markdown(safety_table(p, Limits(p.brake_limit_c, p.tyre_limit_c, False, None), 30.0)) in readme
    for kind, (what, _) in DRILLS.items():
        assert f"| `{kind}` | {what} |" in readme
