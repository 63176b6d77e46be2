"""The type stubs of pegimp_msgs (typings/) agree with the .msg/.srv files and the built classes.

The stubs are what mypy sees instead of the rosidl-generated classes, so a stale or wrong stub
would let a type error through: each class, field, field type and constant is compared with
the classes the build generated.
"""

from __future__ import annotations

import array
import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
GENERATOR = REPO / "scripts" / "gen_msg_stubs"
STUBS = REPO / "typings" / "pegimp_msgs"
SCALARS = {"double": "float", "float": "float", "boolean": "bool", "string": "str",
           **{f"{sign}int{bits}": "int" for sign in ("", "u") for bits in (8, 16, 32, 64)}}


def _stub_classes(path: Path) -> dict[str, ast.ClassDef]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {node.name: node for node in tree.body if isinstance(node, ast.ClassDef)}


def _stub_fields(cls: ast.ClassDef) -> tuple[dict[str, str], dict[str, object]]:
    """(field -> type read, constant -> value) of one stub class."""
    fields: dict[str, str] = {}
    constants: dict[str, object] = {}
    for node in cls.body:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if ast.unparse(node.annotation) == "Final":
                assert node.value is not None
                constants[node.target.id] = ast.literal_eval(node.value)
            else:
                fields[node.target.id] = ast.unparse(node.annotation)
        elif isinstance(node, ast.FunctionDef) and any(
                ast.unparse(d) == "property" for d in node.decorator_list):
            assert node.returns is not None
            fields[node.name] = ast.unparse(node.returns)
    return fields, constants


def _expected_type(ros_type: str) -> str:
    """The stub type of a field that rosidl describes as ``ros_type``."""
    if ros_type.startswith("sequence<"):
        element = ros_type[len("sequence<"):-1].split(",")[0]
        python = _expected_type(element)
        return f"array.array[{python}]" if python in ("int", "float") else f"list[{python}]"
    return SCALARS.get(ros_type, ros_type.split("/")[-1])


def _runtime_classes() -> dict[str, type]:
    import pegimp_msgs.msg
    import pegimp_msgs.srv

    found = {}
    for module in (pegimp_msgs.msg, pegimp_msgs.srv):
        for name in dir(module):
            value = getattr(module, name)
            if isinstance(value, type) and hasattr(value, "get_fields_and_field_types"):
                found[name] = value
    return found


def test_committed_stubs_are_generated_from_the_interfaces():
    completed = subprocess.run([sys.executable, str(GENERATOR), "--check"],
                               capture_output=True, text=True, timeout=60)
    assert completed.returncode == 0, completed.stderr


def test_check_names_a_stale_stub(tmp_path):
    out = tmp_path / "pegimp_msgs"
    subprocess.run([sys.executable, str(GENERATOR), "--out", str(out)], check=True,
                   capture_output=True, timeout=60)
    stale = out / "msg" / "__init__.pyi"
    stale.write_text(stale.read_text(encoding="utf-8").replace("    k_z: float\n", ""),
                     encoding="utf-8")
    completed = subprocess.run([sys.executable, str(GENERATOR), "--check", "--out", str(out)],
                               capture_output=True, text=True, timeout=60)
    assert completed.returncode == 1
    assert str(stale) in completed.stderr


def test_every_built_class_has_a_stub_with_its_fields_and_constants():
    stubs = {**_stub_classes(STUBS / "msg" / "__init__.pyi"),
             **_stub_classes(STUBS / "srv" / "__init__.pyi")}
    runtime = _runtime_classes()
    assert {"TrialResult", "PredictSuccess_Request", "SuggestImpedance_Event"} <= set(runtime)
    assert set(runtime) <= set(stubs), f"no stub for {sorted(set(runtime) - set(stubs))}"
    for name, cls in runtime.items():
        fields, constants = _stub_fields(stubs[name])
        expected = {field: _expected_type(ros_type)
                    for field, ros_type in cls.get_fields_and_field_types().items()}
        assert fields == expected, name
        runtime_constants = {key: getattr(cls, key) for key in vars(type(cls))
                             if key.isupper() and not key.startswith("_")}
        assert constants == runtime_constants, name


def test_services_name_their_request_and_response():
    from pegimp_msgs.srv import PredictSuccess, SuggestImpedance

    services = _stub_classes(STUBS / "srv" / "__init__.pyi")
    for service in (PredictSuccess, SuggestImpedance):
        aliases = {node.target.id: ast.unparse(node.value)
                   for node in services[service.__name__].body
                   if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                   and node.value is not None}
        assert aliases == {"Request": service.Request.__name__,
                           "Response": service.Response.__name__,
                           "Event": service.Event.__name__}


@pytest.mark.parametrize("field, python", [("probability", array.array), ("feasible", list),
                                           ("error", list)])
def test_sequence_types_are_what_the_classes_return(field, python):
    """A numeric sequence reads back as array.array, the others as lists (as the stubs say)."""
    from pegimp_msgs.srv import PredictSuccess

    response = PredictSuccess.Response(probability=[0.5], feasible=[True], error=[""])
    assert isinstance(getattr(response, field), python)
    fields, _ = _stub_fields(_stub_classes(STUBS / "srv" / "__init__.pyi")[
        "PredictSuccess_Response"])
    assert fields[field].startswith(python.__module__ + "." if python is array.array else "list")
