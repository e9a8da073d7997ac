"""The Python examples of README.md and docs/CLIENTS.md run as written (issue 11.4): each document's
```python block is taken from the document itself, pointed at the test daemon instead of
127.0.0.1:50051 and shrunk to N = 64 (a demonstration size; nothing else is changed), and executed
in a temporary directory. It must finish without an exception (c.wait raises JobFailed if the sweep
fails) and write its PNGs. The shell commands of both documents are run by tests/client/docs."""

import math
import os
import re

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "..", "..")
DOCS = ["README.md", "docs/CLIENTS.md"]


def python_blocks(path):
    return re.findall(r"```python\n(.*?)```", open(path, encoding="utf-8").read(), flags=re.S)


@pytest.mark.parametrize("doc", DOCS)
def test_python_example_runs_as_written(doc, daemon, tmp_path, monkeypatch):
    blocks = python_blocks(os.path.join(ROOT, doc))
    assert len(blocks) == 1, f"expected {doc}'s one Python example, found {len(blocks)}"
    code = blocks[0]
    assert 'Client("127.0.0.1:50051")' in code and "n=256" in code
    # The example's own parameters must respect the bound it states (gamma0_I * omega <= 1e-2).
    omega = float(re.search(r"omega=([0-9.e-]+)", code).group(1))
    gammas = [float(x) for x in re.search(r"gamma0_initials=\[([^\]]*)\]", code).group(1).split(",")]
    assert max(gammas) * omega <= 1e-2 + 1e-15, f"{doc}: peak rate {max(gammas) * omega} > 1e-2"
    # A failed sweep must stop the example before it plots (issue 11.4: it printed FAILED and plotted).
    assert re.search(r"^c\.wait\(sweep\[\"id\"\]\)", code, flags=re.M), f"{doc}: the example does not c.wait()"
    code = code.replace('Client("127.0.0.1:50051")', f'Client("127.0.0.1:{daemon.port}")')
    code = code.replace("n=256", "n=64")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{doc} (python example)", "exec"), {"__name__": "doc_example", "math": math})
    for png in ("loop.png", "moduli.png", "theta.png", "phase.png", "chains.png"):
        assert (tmp_path / png).stat().st_size > 1000, png
