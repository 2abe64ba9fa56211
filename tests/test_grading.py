"""Tests of the grading command, ``python test_smmotil.py student_smmotil.py``, on copies of smmotil.py.

Each test copies test_smmotil.py alone into an empty folder, writes a student's file made from
smmotil.py here (an ast transform or a renaming), grades it as an instructor does, and reads the
table by equation and pytest's tally that the command prints.
"""

import ast
import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SOURCE = (ROOT / "smmotil.py").read_text(encoding="utf-8")
TESTS = (ROOT / "test_smmotil.py").read_text(encoding="utf-8")
ROW = r"Eq\. \(\d+\)|Sec\. \d+\.\d+"  # a row of the table: an equation or a section


def _grade(tmp_path, source, *args, command=None):
    """Exit code and output of the grading command (or ``command``) on ``source`` saved as a student's file."""
    run, student = tmp_path / "run", tmp_path / "student" / "student_smmotil.py"  # run: no smmotil.py
    run.mkdir()
    student.parent.mkdir()
    if source is not None:
        student.write_text(source, encoding="utf-8")
    shutil.copy(ROOT / "test_smmotil.py", run / "test_smmotil.py")
    env = {key: value for key, value in os.environ.items() if key != "SMMOTIL_UNDER_TEST"}
    command = command or [sys.executable, "test_smmotil.py", str(student), *args]
    proc = subprocess.run(command, cwd=run, env={**env, "COLUMNS": "400"}, capture_output=True, text=True,
                          timeout=600)
    return proc.returncode, proc.stdout + proc.stderr


def _read(output):
    """The table's rows {label: (passed, run)}, its failures {test: reason}, and the tally {word: count}."""
    rows = {m[1]: (int(m[2]), int(m[3])) for m in re.finditer(rf"^({ROW}|Rules) +(\d+)/(\d+)", output, re.M)}
    failures = dict(re.findall(r"^    (test_\S+): (.*)$", output, re.M))
    tally = re.findall(r"^(?:\d+ \w+, )*\d+ \w+ in [\d.]+s", output, re.M)
    assert rows and len(tally) == 1, output[-3000:]
    return rows, failures, {word: int(n) for n, word in re.findall(r"(\d+) (\w+)", tally[0])}


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    """The test ids of test_smmotil.py, graded (named for an equation or section) and rules (test_rule_...).

    The tests that use it count every graded test as passed or failed, so they need the oracles the graded
    tests use: without POT or SciPy those graded tests skip, and so do these, with the reason."""
    for module, package in (("ot", "POT"), ("scipy", "SciPy")):
        pytest.importorskip(module, reason=f"{package} is not installed: some graded tests skip without it, "
                                           f"so every graded test cannot be counted")
    folder = tmp_path_factory.mktemp("collect")
    for name in ("test_smmotil.py", "smmotil.py"):
        shutil.copy(ROOT / name, folder / name)
    proc = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                           "test_smmotil.py"], cwd=folder, capture_output=True, text=True, timeout=600)
    ids = re.findall(r"^test_smmotil\.py::(test_\S+)$", proc.stdout, re.M)
    graded = [i for i in ids if re.match(r"test_(eq\d+|sec\d+_\d+)_", i)]
    rules = [i for i in ids if i.startswith("test_rule_")]
    assert graded and rules and len(graded) + len(rules) == len(ids), proc.stdout[-3000:]
    return {"graded": graded, "rules": rules}


def _passes_every_graded_test(output, graded):
    rows, failures, tally = _read(output)
    assert not failures and all(passed == run for passed, run in rows.values()), output[-3000:]
    assert tally.get("passed") == len(graded) and "failed" not in tally and "Rules" not in rows, output[-3000:]


class _RemoveChecks(ast.NodeTransformer):
    """Every check of bad input gone: an ``if`` ending in ``raise`` goes, a ``try`` whose handlers raise
    keeps its body, any other ``raise`` becomes ``pass``; MAX_ABS goes. The math is left as it is."""

    def visit_If(self, node):
        if not node.orelse and isinstance(node.body[-1], ast.Raise):
            return None
        return self.generic_visit(node)

    def visit_Try(self, node):
        if all(isinstance(h.body[-1], ast.Raise) for h in node.handlers) and not (node.orelse or node.finalbody):
            return [self.visit(statement) for statement in node.body]
        return self.generic_visit(node)

    def visit_Raise(self, node):
        return ast.Pass()

    def visit_Assign(self, node):
        return None if [ast.unparse(t) for t in node.targets] == ["MAX_ABS"] else node


def _without_checks(source):
    tree = _RemoveChecks().visit(ast.parse(source))
    for node in ast.walk(tree):  # a body left empty (a function or loop that only checked) gets a pass
        if isinstance(getattr(node, "body", None), list) and not node.body:
            node.body = [ast.Pass()]
    return ast.unparse(ast.fix_missing_locations(tree))


def _private_names(source):
    """The private names (_name, not __dunder__) that ``source`` defines at module level."""
    names = set()
    for node in ast.parse(source).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        else:  # assignments: x = ..., x: T = ..., x += ...
            targets = getattr(node, "targets", []) + [getattr(node, "target", None)]
            names |= {n.id for t in targets if t for n in ast.walk(t) if isinstance(n, ast.Name)}
    return {name for name in names if name.startswith("_") and not name.endswith("__")}


def _paper_map():
    """The public functions and classes that smmotil.py's paper map names, in its order."""
    text = ast.get_docstring(ast.parse(SOURCE))
    table = text[text.index("Paper map"):text.index("Notation")]
    defined = {node.name for node in ast.parse(SOURCE).body if isinstance(node, (ast.FunctionDef, ast.ClassDef))}
    return list(dict.fromkeys(word for word in re.findall(r"\b[A-Za-z]\w*\b", table) if word in defined))


def _callers(name):
    """The graded test functions of test_smmotil.py that use sm.<name>, themselves or through a helper."""
    functions = {node.name: node for node in ast.parse(TESTS).body if isinstance(node, ast.FunctionDef)}

    def uses(function, seen):
        for node in ast.walk(functions[function]):  # its body and its decorators (parameters)
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "sm":
                if node.attr == name:
                    return True
            elif isinstance(node, ast.Name) and node.id in functions and node.id not in seen:
                if uses(node.id, seen | {node.id}):
                    return True
        return False

    return {f for f in functions if re.match(r"test_(eq\d+|sec\d+_\d+)_", f) and uses(f, {f})}


def _readme_section():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("**Grading against the tests.**")
    return text[start:text.index("\n## ", start)]


def _readme_commands(tmp_path):
    """The section's two commands, the grading and the grading with the rules, on the file _grade writes."""
    block = re.search(r"```bash\n(.*?)\n```", _readme_section(), re.S)[1]
    commands = [shlex.split(line, comments=True) for line in block.splitlines()]
    student = str(tmp_path / "student" / "student_smmotil.py")
    assert [c[:2] for c in commands] == [[commands[0][0], "test_smmotil.py"]] * 2 and commands[0][0].endswith("python")
    assert commands[1][2:] == ["--rules", *commands[0][2:]] and len(commands[0]) == 3
    return [[sys.executable, *c[1:-1], student] for c in commands]


def test_the_checks_removed_copy_passes_every_graded_test_with_the_table_printed(tmp_path, collected):
    source = _without_checks(SOURCE)
    tree = ast.parse(source)
    assert not any(isinstance(node, ast.Raise) for node in ast.walk(tree))
    assert "MAX_ABS" not in {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)}
    code, output = _grade(tmp_path, source)
    assert code == 0, output[-3000:]
    _passes_every_graded_test(output, collected["graded"])


def test_the_renamed_private_copy_passes_every_graded_test_with_the_table_printed(tmp_path, collected):
    source, private = SOURCE, _private_names(SOURCE)
    for name in private:  # e.g. _array -> _renamed_array, wherever it occurs
        source = re.sub(rf"(?<![\w.]){re.escape(name)}(?!\w)", "_renamed" + name, source)
    assert private and not _private_names(source) & private
    code, output = _grade(tmp_path, source)
    assert code == 0, output[-3000:]
    _passes_every_graded_test(output, collected["graded"])


def test_the_paper_map_names_every_public_function_and_class_of_smmotil():
    public = {node.name for node in ast.parse(SOURCE).body
              if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("_")}
    assert set(_paper_map()) == public and len(public) == 15


@pytest.mark.parametrize("name", _paper_map())
def test_a_missing_public_function_fails_only_the_graded_tests_that_use_it_each_naming_it(tmp_path, collected, name):
    # renamed wherever it occurs, so the functions built on it still work: only the public name is gone
    source = re.sub(rf"\b{name}\b", f"{name}_removed", SOURCE)
    assert f"{name}_removed(" in source or f"class {name}_removed" in source
    code, output = _grade(tmp_path, source)
    rows, failures, tally = _read(output)
    assert code == 1 and failures and all(f"'{name}'" in why for why in failures.values()), failures
    assert {test.split("[")[0] for test in failures} == _callers(name), output[-3000:]
    assert tally["failed"] == len(failures) and tally["passed"] == len(collected["graded"]) - len(failures)


def test_a_never_returning_function_fails_its_tests_naming_it_and_the_bound_and_the_others_pass(tmp_path):
    tree = ast.parse(SOURCE)
    function = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "cost_to_reward")
    function.body.insert(1, ast.parse("while True:\n    pass").body[0])  # after the docstring
    # the tests of Sec. 3.1, 3.2 (no cost_to_reward) and a few of Sec. 3.3: a small bound, a quick run
    code, output = _grade(tmp_path, ast.unparse(tree), "--timeout", "0.5",
                          "-k", "sec3_1 or sec3_2 or cost_to_reward or reward_fn_defaults")
    rows, failures, tally = _read(output)
    assert code == 1 and rows["Sec. 3.1"][0] == rows["Sec. 3.1"][1] and rows["Sec. 3.2"][0] == rows["Sec. 3.2"][1]
    assert {test.split("[")[0] for test in failures} == {
        "test_sec3_3_cost_to_reward_is_alpha_exp_minus_beta_n_cost_or_minus_n_cost_by_hand",
        "test_sec3_3_reward_fn_defaults_are_the_paper_values"}, output[-3000:]  # directly, and through reward_fn
    assert all(re.match(r"TimeoutError\b.*\bcost_to_reward\b.*\b0\.5 s\b", why) for why in failures.values()), failures
    assert tally["failed"] == len(failures) == 7 and tally["passed"] == rows["Sec. 3.1"][1] + rows["Sec. 3.2"][1]


def test_a_syntax_error_gives_one_line_naming_the_file_and_the_line_then_every_graded_test_failed(
        tmp_path, collected):
    lines = SOURCE.splitlines(keepends=True)
    lineno = next(i for i, line in enumerate(lines, 1) if line.startswith("def cost_to_reward(costs, n,"))
    lines[lineno - 1] = lines[lineno - 1].replace("(costs, n,", "(costs n,")
    code, output = _grade(tmp_path, "".join(lines))
    said = [line for line in output.splitlines() if "SyntaxError" in line]
    assert len(said) == 1 and str(tmp_path / "student" / "student_smmotil.py") in said[0], output[-3000:]
    assert re.search(rf"\bline {lineno}\b", said[0]) and "Traceback" not in output and "Interrupted" not in output
    rows, failures, tally = _read(output)
    assert code == 1 and tally == {"failed": len(collected["graded"]), "deselected": len(collected["rules"])}
    assert all(passed == 0 for passed, _ in rows.values()) and not failures  # the reason is said once


def test_the_readme_grading_command_runs_every_graded_test_and_no_rule_and_no_self_test(tmp_path, collected):
    code, output = _grade(tmp_path, SOURCE, command=_readme_commands(tmp_path)[0])
    assert code == 0, output[-3000:]
    _passes_every_graded_test(output, collected["graded"])
    assert _read(output)[2]["deselected"] == len(collected["rules"])
    assert "subprocess" not in TESTS  # no test of test_smmotil.py runs the grading again


def test_the_readme_command_with_rules_adds_the_input_rules_as_a_row_of_the_table(tmp_path, collected):
    code, output = _grade(tmp_path, SOURCE, command=_readme_commands(tmp_path)[1])
    rows, failures, tally = _read(output)
    assert code == 0 and rows["Rules"] == (len(collected["rules"]),) * 2 and not failures, output[-3000:]
    assert tally == {"passed": len(collected["graded"]) + len(collected["rules"])}


def test_the_readme_sentence_on_w2_1d_costs_returning_zeros_names_the_rows_that_fail(tmp_path):
    section = " ".join(_readme_section().split())
    sentence = section[section.index("return zeros"):section.index("the other rows pass")]
    named, once = set(re.findall(ROW, sentence)), re.findall(rf"one test of ({ROW})", sentence)
    tree = ast.parse(SOURCE)
    function = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "w2_1d_costs")
    lines = SOURCE.splitlines(keepends=True)
    last = function.body[-1]  # its last line, as the README says, returns zeros of the same shape
    assert isinstance(last, ast.Return) and last.lineno == last.end_lineno
    lines[last.lineno - 1] = " " * last.col_offset + "return np.zeros(np.shape(x))\n"
    code, output = _grade(tmp_path, "".join(lines))
    rows, failures, tally = _read(output)
    assert code == 1 and {row for row, (passed, run) in rows.items() if passed < run} == named, output[-3000:]
    assert once and all(rows[row][1] - rows[row][0] == 1 for row in once), rows


def test_grading_a_path_that_is_not_a_file_is_a_usage_error_naming_it(tmp_path):
    code, output = _grade(tmp_path, None)  # no file written
    assert code == 2 and "student_smmotil.py is not a file" in output and "passed" not in output
