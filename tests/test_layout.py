"""The architecture, pinned: the arrows between the packages point one way, and a public name
is the name of what it names."""

import ast
import inspect
import pathlib
import types

import jaxwear

ROOT = pathlib.Path(jaxwear.__file__).parent

# Public names re-exported under another name than their definition's: none is allowed; an entry
# here (public name -> definition name) would be a documented exception.
RENAMED: dict[str, str] = {}


def _imports(path: pathlib.Path) -> set[str]:
    """Every module `path` imports (at any depth of the file), as absolute dotted names."""
    parts = ("jaxwear",) + path.relative_to(ROOT).with_suffix("").parts
    package = parts[:-1]  # the package a relative import starts from
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join(base + ((node.module,) if node.module else ()))
            else:
                name = node.module
            out.add(name)
            out.update(f"{name}.{a.name}" for a in node.names)
    return out


def _modules(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def test_numerics_and_the_rheology_import_no_physics_package():
    physics = ("jaxwear._macro", "jaxwear._meso", "jaxwear._calibration", "jaxwear.report")
    seen = set()
    for path in _modules("_numerics") + [ROOT / "_rheology.py"]:
        imports = _imports(path)
        seen |= imports
        up = sorted(m for m in imports if m.startswith(physics))
        where = path.relative_to(ROOT.parent)
        assert not up, f"{where} imports {up}: pass it in as a value, or move it down"
    # the parser resolves relative imports (not vacuous): multigrid's stencil and check_range
    assert "jaxwear._numerics.stencil" in seen
    assert "jaxwear._validation.check_range" in seen


def test_every_public_name_is_the_name_of_its_definition():
    checked = 0
    for name in dir(jaxwear):
        if name.startswith("_"):
            continue
        obj = getattr(jaxwear, name)
        if isinstance(obj, types.ModuleType) or not hasattr(obj, "__name__"):
            continue  # constants (BASE, TAB_B2, ...) and submodules have no definition name
        if not (inspect.isclass(obj) or inspect.isfunction(obj) or callable(obj)):
            continue
        assert obj.__name__ == RENAMED.get(name, name), (
            f"jaxwear.{name} is {obj.__module__}.{obj.__name__}: name the definition {name}"
        )
        checked += 1
    assert checked > 100  # the namespace was read (about 150 names)
