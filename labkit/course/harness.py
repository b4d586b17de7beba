"""Try answers against a notebook's graded cells, in one live kernel (for tests and for
instructors who write exercises).

:class:`Harness` copies an instructor notebook into a working folder, starts a kernel there
(with the environment given, e.g. a student's ``LABKIT_DATA``), runs every cell once, and then
grades any answer: :meth:`Harness.grade` runs the answer's code in place of the exercise's
solution cell, then the graded cell as the autograder runs it (visible and hidden parts),
and passes only if the static audit (:mod:`labkit.course.audit`) finds nothing, the answer ran
and the graded cell raised nothing, the same rules as ``course autograde``. After each try the
instructor's solution is run again, so one wrong answer never leaks into the next try (errors
carried forward are tried on purpose with :meth:`Harness.grade_chain`).

Running the notebook once and the answers as cells keeps a harness of hundreds of answers
to seconds per chapter instead of one nbgrader run per answer.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from labkit.course.audit import (SOLUTION_SUFFIX, answer_names, cell_findings,
                                 method_findings, method_functions, notebook_names)
from labkit.i18n import _

#: how an answer of a simple kind crosses from one kernel to another (:meth:`Harness.answers`)
_DUMP = r"""
def _lk_dump(names):
    import json, numpy
    out = {}
    for n in names:
        v = globals().get(n, None)
        if isinstance(v, (bool, numpy.bool_)):
            out[n] = repr(bool(v))
        elif isinstance(v, (int, numpy.integer)):
            out[n] = repr(int(v))
        elif isinstance(v, (float, numpy.floating)) or (isinstance(v, numpy.ndarray) and v.ndim == 0
                                                          and not numpy.iscomplexobj(v)):
            out[n] = repr(float(v))
        elif isinstance(v, (complex, numpy.complexfloating)):
            out[n] = repr(complex(v))
        elif isinstance(v, numpy.ndarray) and numpy.issubdtype(v.dtype, numpy.number):
            out[n] = "np.array(" + repr(v.tolist()) + ")"
        elif isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v):
            out[n] = repr(list(v))
        elif type(v).__name__ == "TransferFunction" and v.ninputs == v.noutputs == 1:
            num, den = (list(map(float, p[0][0])) for p in (v.num, v.den))
            dt = v.dt if v.dt in (None, True) else float(v.dt)
            out[n] = f"_lk_ctl.tf({num!r}, {den!r}, {dt!r}, name={n + '_handed'!r})"
        else:
            out[n] = None
    print(json.dumps(out))
"""


@dataclass
class Verdict:
    passed: bool
    why: str = ""


def _source(cell) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def _meta(cell) -> dict:
    return (cell.get("metadata") or {}).get("nbgrader") or {}


class HarnessError(RuntimeError):
    pass


class Harness:
    """One instructor notebook run once in a live kernel, ready to grade answers.

    ``folder``: where the kernel runs (the notebook is copied there; a student's ``data/``
    may already be in it); default a temporary folder. ``env``: extra environment variables
    for the kernel. Use as a context manager."""

    def __init__(self, notebook, folder=None, env: dict | None = None, timeout: float = 600):
        import nbformat
        from nbclient import NotebookClient

        self.path = Path(notebook)
        self._tmp, self._ctx, self._names, self._method_names = None, None, None, None
        if folder is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="labkit-harness-")
            folder = self._tmp.name
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        shutil.copy2(self.path, self.folder / self.path.name)
        self.nb = nbformat.read(self.folder / self.path.name, as_version=4)
        self.cells = {(_meta(c).get("grade_id")): c for c in self.nb.cells if _meta(c)}
        self.solutions = {gid[: -len(SOLUTION_SUFFIX)]: c for gid, c in self.cells.items()
                          if gid and gid.endswith(SOLUTION_SUFFIX) and c.cell_type == "code"}
        self.graded = {gid: c for gid, c in self.cells.items()
                       if _meta(c).get("grade") and c.cell_type == "code"}
        import os
        kernel_env = dict(os.environ, **(env or {}))
        self.client = NotebookClient(self.nb, timeout=int(timeout), allow_errors=True,
                                     kernel_name="python3",
                                     resources={"metadata": {"path": str(self.folder)}})
        self._ctx = self.client.setup_kernel(env=kernel_env, cwd=str(self.folder))
        self._ctx.__enter__()
        try:
            for i, cell in enumerate(self.nb.cells):
                if cell.cell_type != "code":
                    continue
                self.client.execute_cell(cell, i)
                err = self._error(cell)
                if err:
                    raise HarnessError(_(
                            "{path_name}: cell {i} raised {err}").format(
                            path_name=self.path.name, i=i, err=err))
            self._exec(_DUMP)
        except BaseException:
            self.close()
            raise

    # -- plumbing ----------------------------------------------------------------------
    @staticmethod
    def _error(cell) -> str:
        for o in cell.get("outputs", []):
            if o.get("output_type") == "error":
                return f"{o.get('ename')}: {o.get('evalue')}"
        return ""

    def _exec(self, code: str):
        import nbformat

        cell = nbformat.v4.new_code_cell(code)
        self.nb.cells.append(cell)          # nbclient writes the result back by index
        try:
            self.client.execute_cell(cell, len(self.nb.cells) - 1)
        finally:
            self.nb.cells.pop()
        return cell

    def run(self, code: str) -> str:
        """Run code in the kernel; returns the error ("" when none)."""
        return self._error(self._exec(code))

    def output(self, code: str) -> str:
        cell = self._exec(code)
        err = self._error(cell)
        if err:
            raise HarnessError(err)
        return "".join(o.get("text", "") for o in cell.outputs if o.get("name") == "stdout")

    def close(self):
        if self._ctx is not None:
            try:
                self._ctx.__exit__(None, None, None)
            finally:
                self._ctx = None
                if self._tmp is not None:
                    self._tmp.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- grading -----------------------------------------------------------------------
    def answer_names(self, grade_id: str) -> set[str]:
        return answer_names(_source(self.solutions[grade_id]), _source(self.graded[grade_id]))

    def _check_only(self, grade_id: str) -> Verdict:
        err = self.run(_source(self.graded[grade_id]))
        return Verdict(not err, err)

    def grade(self, grade_id: str, answer: str | None = None, restore: bool = True) -> Verdict:
        """Grade ``answer`` (code that replaces the solution cell of ``grade_id``; default the
        instructor's own) as ``course autograde`` does. The instructor's solution runs again
        afterwards unless ``restore=False``."""
        if grade_id not in self.graded:
            raise HarnessError(_(
                    "{path_name}: no graded cell {grade_id}").format(
                    path_name=self.path.name, grade_id=grade_id))
        code = _source(self.solutions[grade_id]) if answer is None else answer
        try:
            found = cell_findings(code, self._notebook_names())
            found += method_findings(code, self._methods().get(grade_id + SOLUTION_SUFFIX, set()))
            if found:
                return Verdict(False, "audit: " + "; ".join(found))
            missing = self.answer_names(grade_id) - _bound(code)
            if missing:
                return Verdict(False, _("audit: {names} not computed in the answer").format(
                    names=", ".join(sorted(missing))))
            err = self.run(code)
            if err:
                return Verdict(False, _("the answer raised {err}").format(err=err))
            return self._check_only(grade_id)
        finally:
            if restore and answer is not None:
                self.restore(grade_id)

    def restore(self, grade_id: str) -> None:
        err = self.run(_source(self.solutions[grade_id]))
        if err:
            raise HarnessError(_(
                    "{path_name}: the instructor's {grade_id} raised {err}").format(
                    path_name=self.path.name, grade_id=grade_id, err=err))

    def grade_chain(self, first: str, answer: str, then: list[str]) -> dict:
        """Errors carried forward: ``answer`` for ``first``, then the instructor's own code
        for each exercise of ``then`` (which builds on the student's earlier value). Returns
        {grade_id: Verdict}; everything is restored afterwards."""
        out = {first: self.grade(first, answer, restore=False)}
        try:
            for gid in then:
                out[gid] = self.grade(gid, None)
        finally:
            for gid in [first, *then]:
                self.restore(gid)
        return out

    def answers(self, grade_id: str) -> dict:
        """The current values of an exercise's answers as Python source (``None`` for a value
        that is not a number, truth value, numeric array or SISO transfer function; a transfer
        function's source needs ``import control as _lk_ctl``): to hand one student's answers
        in as another's."""
        names = sorted(self.answer_names(grade_id))
        return json.loads(self.output(f"_lk_dump({names!r})").strip().splitlines()[-1])

    def _methods(self) -> dict:
        if self._method_names is None:
            self._method_names = method_functions(json.loads(json.dumps(self.nb)))
        return self._method_names

    def _notebook_names(self) -> set[str]:
        if self._names is None:
            self._names = notebook_names(json.loads(json.dumps(self.nb)))
        return self._names


def _bound(code: str) -> set[str]:
    from labkit.course.audit import _parse, _stored
    tree = _parse(code)
    return _stored(tree) if tree is not None else set()
