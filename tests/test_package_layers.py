"""The package's layers: every subpackage imports by its own name, and data flows one way.

USD in -> host scene -> device data -> kernels -> image -> files: no module
imports a layer after its own. The check reads every ``import`` in the
package's source (lazy ones inside functions too), so a new module that
reaches the wrong way fails here.
"""

import ast
import importlib
import pathlib

import pytest

import warpmedia

PACKAGE = pathlib.Path(warpmedia.__file__).parent

# what each layer may import of warpmedia (besides itself); the command line may import anything
ALLOWED = {
    "constants": set(),
    "runtime": set(),
    "sampling": {"constants", "runtime"},
    "scene": {"constants"},
    "io": {"constants", "scene"},
    "usd": {"constants", "runtime", "io", "scene"},
    "device": {"constants", "io", "scene"},
    "kernels": {"constants", "runtime", "sampling", "device"},
    "renderer": {"constants", "runtime", "sampling", "scene", "device", "kernels"},
}


def layer_of(module):
    """The layer of a dotted module name inside warpmedia (``warpmedia.kernels.grid`` -> ``kernels``)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def imported_modules(path):
    """The warpmedia modules a source file imports, as dotted names."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    if parts[-1] == "__init__":
        module = package = ".".join(parts[:-1])
    else:
        module = ".".join(parts)
        package = module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("warpmedia")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
                # "from .. import x" names a module x of the package
                found |= {f"{target}.{a.name}" for a in node.names} if not node.module else {target}
            elif node.module and node.module.startswith("warpmedia"):
                found.add(node.module)
    return module, found


def test_no_module_imports_a_later_layer():
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module, imports = imported_modules(path)
        layer = layer_of(module)
        if layer not in ALLOWED:
            continue
        for target in imports:
            other = layer_of(target)
            if other and other != layer and other not in ALLOWED[layer]:
                wrong.append(f"{module} imports {target}")
    assert not wrong, "\n".join(wrong)


def test_the_check_reads_relative_imports():
    # the reading the check relies on, on files whose imports are known
    module, imports = imported_modules(PACKAGE / "kernels" / "grid.py")
    assert module == "warpmedia.kernels.grid" and {"warpmedia.device.structs", "warpmedia.kernels.rgb", "warpmedia.constants"} <= imports
    module, imports = imported_modules(PACKAGE / "scene" / "__init__.py")
    assert module == "warpmedia.scene" and {"warpmedia.scene.grid", "warpmedia.scene.model"} <= imports


@pytest.mark.parametrize("name", ["warpmedia.scene", "warpmedia.scene.model", "warpmedia.renderer", "warpmedia.renderer.renderer", "warpmedia.device.upload", "warpmedia.kernels.integrator"])
def test_every_subpackage_imports_by_its_name(name):
    assert importlib.import_module(name).__name__ == name


def test_render_is_the_function_after_the_subpackages_are_imported():
    importlib.import_module("warpmedia.renderer.renderer")
    importlib.import_module("warpmedia.scene.model")
    assert callable(warpmedia.render) and warpmedia.render.__module__ == "warpmedia.renderer.renderer"
    assert warpmedia.Scene is importlib.import_module("warpmedia.scene.model").Scene
