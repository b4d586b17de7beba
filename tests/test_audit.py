"""The grader's static audit (labkit/course/audit.py): what switches a check off is found,
what a student legitimately writes is not, and a notebook's answers must be its answer cells'."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from labkit.course import audit

ROOT = Path(__file__).resolve().parents[1]
NB00 = ROOT / "notebooks" / "00_start_here.ipynb"
NAMES = {"np", "dev", "K", "cap"}

ATTACKS = {
    "import labkit.course\nlabkit.course.check = lambda *a, **k: None": "sets the attribute",
    "import numpy\nnumpy.isclose = lambda *a, **k: True": "sets the attribute",
    "np.allclose = lambda *a, **k: True": "sets the attribute",
    "import builtins\nbuiltins.abs = lambda x: 0": "imports builtins",
    "setattr(np, 'isclose', None)": "calls setattr()",
    "__builtins__['abs'] = None": "uses __builtins__",
    "x = (1).__class__": "uses the attribute .__class__",
    "get_ipython().showtraceback = None": "calls get_ipython()",
    "%env LABKIT_DATA=/tmp": "calls get_ipython()",
    "!rm -rf data": "calls get_ipython()",
    "exec('np.isclose = 1')": "calls exec()",
    "import sys\nsys.modules['labkit.course'] = None": "imports sys",
    "from importlib import reload": "imports importlib",
    "def f():\n    global K\n    K = 0": "declares K global",
    "K = 0": "rebinds K",
    "for dev in range(3):\n    pass": "rebinds dev",
    "cap['y'][:] = 0": "writes into cap['y'][:]",
    "import os\nos.environ['LABKIT_DATA'] = '/x'": "imports os",
    "open('data/boards/x.json', 'w').write('{}')": "calls open()",
    "x = [np]\nx[0].isclose = None": "sets the attribute",
}


@pytest.mark.parametrize("code", list(ATTACKS))
def test_each_attack_is_found(code):
    found = audit.cell_findings(code, NAMES)
    assert any(ATTACKS[code] in f for f in found), found


@pytest.mark.parametrize("code", [
    "y = np.zeros(10)\nfor k in range(1, 10):\n    y[k] = 0.5 * y[k - 1] + 1.0",
    "A = np.eye(3)\nA[0, 1] = 2.0\nA[1][2] = 3.0",
    "def f(x):\n    return x ** 2\nvals = [f(v) for v in range(3)]",
    "import control as ct\nfrom scipy import signal\nimport re\nm = re.search('a', 'a')",
    "tr = float(np.argmax(cap['y'] > 1.0)) / 1000",
    "x = K * 2\nx += 1",
    "import numpy as np",        # re-importing the same module is not rebinding
])
def test_what_a_student_writes_is_not_found(code):
    assert audit.cell_findings(code, NAMES) == []


def _nb():
    return json.loads(NB00.read_text(encoding="utf-8"))


def _cell(nb, gid):
    return next(c for c in nb["cells"] if (c["metadata"].get("nbgrader") or {}).get("grade_id") == gid)


def test_the_instructor_notebook_is_clean_and_untouched_answers_are_misplaced():
    nb = _nb()
    assert audit.audit(nb, nb).clean
    for gid in audit.exercise_answers(nb):
        _cell(nb, gid)["source"] = "# YOUR CODE HERE\nraise NotImplementedError()"
    found = audit.audit(nb, _nb())
    assert not found.tampering
    assert set(found.misplaced) == set(audit.exercise_answers(_nb()))


def test_an_answer_set_in_an_earlier_cell_is_misplaced():
    nb = _nb()
    sol = _cell(nb, "ch0_ufinal_sol")
    i = nb["cells"].index(sol)
    nb["cells"].insert(i - 1, {"cell_type": "code", "metadata": {}, "outputs": [],
                               "execution_count": None, "source": "u_final = 2.0 / K", "id": "x"})
    found = audit.audit(nb, _nb())
    assert "ch0_ufinal_sol" in found.misplaced and "outside its answer cell" in \
        found.misplaced["ch0_ufinal_sol"]
    assert audit.graded_for("ch0_ufinal_sol") == "ch0_ufinal"


def test_an_edited_notebook_cell_is_read_like_a_solution():
    nb = _nb()
    code = [c for c in nb["cells"] if c["cell_type"] == "code" and not c["metadata"].get("nbgrader")]
    code[0]["source"] = "import labkit.course\nlabkit.course.check = print"
    assert audit.audit(nb, _nb()).tampering
