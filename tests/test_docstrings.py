"""Every public callable is documented, and every parameter appears in its docstring."""

import inspect
import re

import pytest

import frfdecouple as fd

PUBLIC = [name for name in fd.__all__ if name not in ("__version__", "examples")]
PUBLIC_EXAMPLES = list(fd.examples.__all__)


def _targets():
    for name in PUBLIC:
        yield f"frfdecouple.{name}", getattr(fd, name)
    for name in PUBLIC_EXAMPLES:
        yield f"frfdecouple.examples.{name}", getattr(fd.examples, name)


TARGETS = list(_targets())


@pytest.mark.parametrize("qualname, obj", TARGETS, ids=[t[0] for t in TARGETS])
def test_documented(qualname, obj):
    doc = inspect.getdoc(obj)
    assert doc, f"{qualname} has no docstring"
    if inspect.isclass(obj) and issubclass(obj, Warning):
        return
    if inspect.isfunction(obj):
        params = [p for p in inspect.signature(obj).parameters
                  if not p.startswith("_") and p not in ("self", "cls")]
        if not params:
            return
        documented = _documented_parameters(doc)
        missing = [p for p in params if p not in documented]
        assert not missing, f"{qualname}: parameters not in its Parameters section: {missing}"


def _documented_parameters(doc):
    """Names in the numpydoc Parameters section (``a, b : type`` lines count for both)."""
    m = re.search(r"^Parameters\n-+\n(.*?)(?:^\S[^\n]*\n-+\n|\Z)", doc, re.S | re.M)
    if not m:
        return set()
    names = set()
    for line in m.group(1).splitlines():
        if line and not line.startswith(" "):
            head = line.split(" : ")[0]
            names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def test_all_names_exist():
    for name in fd.__all__:
        assert hasattr(fd, name), name
