"""No function in the production code runs over 60 lines unless its docstring says why."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Final

REPO: Final = Path(__file__).resolve().parent.parent
MAX_LINES: Final = 60
REASON: Final = "Long because"


def python_sources() -> list[Path]:
    """The package's modules and the Python scripts (a python shebang) in scripts/."""
    modules = [p for p in (REPO / "pegimp_ros").rglob("*.py") if not p.name.endswith("_pb2.py")]
    scripts = [p for p in sorted((REPO / "scripts").iterdir())
               if p.is_file() and p.read_bytes()[:80].split(b"\n")[0].startswith(b"#!")
               and b"python" in p.read_bytes()[:80].split(b"\n")[0]]
    return modules + scripts


def long_functions(source: str, name: str) -> list[str]:
    """Functions over :data:`MAX_LINES` lines without a "Long because" reason in the docstring."""
    found = []
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = (node.end_lineno or node.lineno) - node.lineno + 1
            if length > MAX_LINES and REASON not in (ast.get_docstring(node) or ""):
                found.append(f"{name}:{node.lineno} {node.name} ({length} lines)")
    return found


def test_no_long_function_without_a_reason():
    found = [line for path in python_sources()
             for line in long_functions(path.read_text(), str(path.relative_to(REPO)))]
    assert not found, ("split these functions into named steps, or say why in the docstring "
                       f"('{REASON} ...'):\n" + "\n".join(found))


def test_the_check_sees_a_long_function_and_accepts_a_reason():
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_LINES))
    assert long_functions(f"def f():\n{body}", "m.py") == [f"m.py:1 f ({MAX_LINES + 1} lines)"]
    reasoned = f'def f():\n    """{REASON} the steps share one state."""\n{body}'
    assert long_functions(reasoned, "m.py") == []
    assert long_functions("def g():\n    return 1\n", "m.py") == []
