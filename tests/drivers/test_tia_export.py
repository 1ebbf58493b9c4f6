"""`rig-daq plc export`: the TIA Portal sources lay the DBs out exactly as the map says. The offsets
are recomputed from the generated text by the S7 rules for non-optimised blocks, written out here
independently of the exporter: a BOOL takes the next bit; a BYTE the next whole byte; anything
wider the next even byte."""

import re
import subprocess
import sys

import pytest

from drivers.s7.dbmap import BLOCKS

SIZE = {"Byte": 1, "Int": 2, "UInt": 2, "Real": 4, "DInt": 4, "UDInt": 4}


def s7_layout(source: str) -> dict[str, tuple[str, int, int]]:
    """name → (type, byte, bit) as TIA lays out the STRUCT of a non-optimised DATA_BLOCK."""
    body = source[source.index("STRUCT"):source.index("END_STRUCT")]
    at_byte, at_bit, out = 0, 0, {}
    for name, kind in re.findall(r"^\s+(\w+) : (\w+);", body, flags=re.M):
        if kind == "Bool":
            out[name] = (kind, at_byte, at_bit)
            at_bit += 1
            if at_bit == 8:
                at_byte, at_bit = at_byte + 1, 0
            continue
        if at_bit:
            at_byte, at_bit = at_byte + 1, 0
        if SIZE[kind] > 1 and at_byte % 2:
            at_byte += 1
        out[name] = (kind, at_byte, 0)
        at_byte += SIZE[kind]
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("plc")
    done = subprocess.run([sys.executable, "-m", "rig_daq", "plc", "export", "--out", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.parametrize("block", BLOCKS, ids=lambda b: b.name)
def test_offsets_from_the_generated_source_are_the_maps(exported, block):
    source = (exported / f"DB{block.number}_{block.name}.db").read_text()
    assert f'DATA_BLOCK "{block.name}"' in source and "{ S7_Optimized_Access := 'FALSE' }" in source
    assert "NON_RETAIN" in source and source.rstrip().endswith("END_DATA_BLOCK") and source.isascii()
    layout = s7_layout(source)
    kind = {"REAL": "Real", "INT": "Int", "UINT": "UInt", "DINT": "DInt", "UDINT": "UDInt", "BOOL": "Bool"}
    for f in block.fields:
        assert layout[f.name] == (kind[f.kind], f.offset, f.bit if f.kind == "BOOL" else 0), f.name
    ours = [n for n in layout if not n.startswith("spare_")]
    assert ours == [f.name for f in sorted(block.fields, key=lambda f: (f.offset, f.bit))]   # map order
    for f in block.fields:                                            # each variable carries its comment
        assert re.search(rf"^\s+{f.name} : \w+;   // \S", source, flags=re.M), f.name


def test_the_readme_names_the_addresses_and_the_settings(exported):
    readme = (exported / "README.md").read_text()
    assert "Permit access with PUT/GET" in readme and "Optimized block access" in readme
    assert "DB10.DBW14" in readme and "DB12.DBX30.3" in readme and "DB11.DBD36" in readme
    assert sorted(p.name for p in exported.iterdir()) == ["DB10_RIG_CMD.db", "DB11_RIG_PAR.db", "DB12_RIG_ACT.db",
                                                          "README.md"]
