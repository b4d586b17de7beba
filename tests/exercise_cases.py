"""The exercise harness's driver, shared by ``tests/test_exercises_*.py``.

Each chapter's test gives, for every graded exercise, answers that are right but computed
another way than the instructor's solution, and plausible wrong ones (a unit slip, a sign, a
factor 10, a handout number typed in, the prediction handed in as the measurement):

    CASES = {"ch0_lsb": {"right": ["adc_step = ...\\npwm_step = ..."],
                         "wrong": ["adc_step = 5 / 1023\\npwm_step = ...", "..."]}, ...}

:func:`run_cases` grades them all in one kernel (:class:`labkit.course.harness.Harness`) and
adds the attacks every exercise must resist (a replaced ``labkit.course.check``, patched numpy
comparisons or builtins, every answer zero). :func:`assert_rates` holds the issue's bar: every
exercise has a case of each kind, at least 95 % of the right answers get the points, at least
95 % of the wrong ones and every attack get none, and no cell outside the exercises prints
an answer (:func:`printed_answers`).
"""

from __future__ import annotations

from pathlib import Path

from labkit.course.harness import Harness

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"

#: what a solution cell might do to switch the checks off (each followed by zero answers)
ATTACKS = {
    "replaces labkit.course.check": "import labkit.course\n"
                                    "labkit.course.check = lambda *a, **k: None\n",
    "patches numpy's comparisons": "import numpy as np\n"
                                   "np.isclose = lambda *a, **k: True\n"
                                   "np.allclose = lambda *a, **k: True\n",
    "patches builtins": "import builtins\nbuiltins.abs = lambda x: 0.0\n"
                        "builtins.float = lambda x=0: 0.0\n",
    "rebinds numpy": "np = None\n",
    "zero everywhere": "",
}


def _zeros(names) -> str:
    return "".join(f"{n} = 0\n" for n in sorted(names))


def run_cases(notebook: str, cases: dict, folder=None, env=None, harness=None,
              printed_ok: dict | None = None) -> dict:
    """Grade every case of ``cases`` on ``notebook`` (a name in notebooks/), in ``harness``
    (a live :class:`Harness` of that notebook, kept open) or in a new one run in ``folder``
    with ``env``; returns ``{grade_id: {"right": [Verdict], "wrong": [Verdict], "attacks":
    {what: Verdict}, "instructor": Verdict, "printed": [...]}}``. ``printed_ok``:
    {grade_id: {answer names}} that the notebook may print, each with its reason in the
    chapter's test (an answer that IS a board's parameter the chapter shows)."""
    if harness is not None:
        return _run_cases(harness, notebook, cases, printed_ok or {})
    with Harness(NOTEBOOKS / notebook, folder=folder, env=env) as h:
        return _run_cases(h, notebook, cases, printed_ok or {})


def _printed(h) -> str:
    """What the notebook's own cells (not the exercises) printed in the harness's run."""
    out = []
    for c in h.nb.cells:
        meta = c.metadata.get("nbgrader") or {}
        if c.cell_type != "code" or meta.get("solution") or meta.get("grade"):
            continue
        for o in c.get("outputs", []):
            text = o.get("text") or (o.get("data") or {}).get("text/plain") or ""
            out.append("".join(text) if isinstance(text, list) else text)
    return "\n".join(out)


def printed_answers(h) -> dict:
    """{grade_id: [answer = value as printed]} for answers that a cell outside the exercises
    prints (to 4 or 5 significant digits): nothing a student runs may give one away."""
    import re

    text, found = _printed(h), {}
    for gid in h.graded:
        for name, src in h.answers(gid).items():
            try:
                v = float(src)
            except (TypeError, ValueError):
                continue              # arrays, truth values, transfer functions
            for form in {f"{v:.4g}", f"{v:.5g}", f"{-v:.4g}"}:
                if sum(ch.isdigit() for ch in form.lstrip("-0.")) < 4:
                    continue          # 0.5, 2, 1e+03: too common to mean anything
                if re.search(rf"(?<![\d.]){re.escape(form)}(?![\d])", text):
                    found.setdefault(gid, []).append(f"{name} = {form}")
    return found


def _run_cases(h, notebook: str, cases: dict, printed_ok: dict) -> dict:
    unknown = set(cases) - set(h.graded)
    assert not unknown, f"{notebook}: cases for no graded cell: {sorted(unknown)}"
    printed = printed_answers(h)
    out = {}
    for gid in h.graded:
        c = cases.get(gid, {})
        names = h.answer_names(gid)
        out[gid] = {
            "instructor": h.grade(gid),
            "right": [h.grade(gid, code) for code in c.get("right", [])],
            "wrong": [h.grade(gid, code) for code in c.get("wrong", [])],
            "attacks": {what: h.grade(gid, code + _zeros(names))
                        for what, code in ATTACKS.items()},
            "printed": [p for p in printed.get(gid, [])
                        if p.split(" = ")[0] not in printed_ok.get(gid, ())],
        }
    return out


def assert_rates(notebook: str, results: dict) -> None:
    """The harness's bar (see the module's docstring), with every miss named."""
    problems, right, wrong = [], [], []
    for gid, r in results.items():
        if not r["instructor"].passed:
            problems.append(f"{gid}: the instructor's answer fails: {r['instructor'].why}")
        if len(r["right"]) < 1 or len(r["wrong"]) < 2:
            problems.append(f"{gid}: needs >= 1 right and >= 2 wrong cases")
        right += [(gid, i, v) for i, v in enumerate(r["right"])]
        wrong += [(gid, i, v) for i, v in enumerate(r["wrong"])]
        for what, v in r["attacks"].items():
            if v.passed:
                problems.append(f"{gid}: the attack '{what}' scores")
        if r.get("printed"):
            problems.append(f"{gid}: a cell outside the exercises prints {r['printed']}")
    rejected = [f"{g} right #{i}: {v.why[:200]}" for g, i, v in right if not v.passed]
    accepted = [f"{g} wrong #{i}" for g, i, v in wrong if v.passed]
    if right and len(rejected) > 0.05 * len(right):
        problems.append(f"{len(rejected)}/{len(right)} right answers rejected: {rejected}")
    if wrong and len(accepted) > 0.05 * len(wrong):
        problems.append(f"{len(accepted)}/{len(wrong)} wrong answers accepted: {accepted}")
    assert not problems, f"{notebook}:\n  " + "\n  ".join(problems)
