"""Struct arguments of warpmedia's Warp functions, passed by reference in the CPU code.

Warp's code generator declares a ``@wp.struct`` argument of a ``@wp.func`` by
value, so every call that the C++ compiler does not inline copies it. The
renderer's ``SceneData`` is 856 bytes (each array in it is a 56-byte
descriptor) and a camera sample makes a dozen such calls: the copies were
about 15% of its time (docs/decisions.md).

``install()`` wraps Warp's ``codegen_func`` so that in warpmedia's own
functions, on the CPU, a struct argument that the function never writes to
(no assignment to its name, a field or an element anywhere in its body) is
declared ``T&``. The function then reads the caller's value in place: the same
value, so images are bit-identical. Everything else is generated as Warp
writes it: other people's functions, CUDA code, and arguments a function
writes to, which keep the semantics of a local copy.

Should a Warp release write its headers differently, nothing matches and the
code stays Warp's own; ``tests/test_warp_codegen.py`` notices.
"""

import ast
import re

import warp._src.codegen as _codegen

MODULE_PREFIXES = ("warpmedia.",)  # whose functions get reference arguments


def written_names(tree):
    """The names that a function's body assigns to, or writes a field or element of (the roots of stores)."""
    names = set()
    for node in ast.walk(tree):
        if not isinstance(getattr(node, "ctx", None), (ast.Store, ast.Del)):
            continue
        root = node
        while isinstance(root, (ast.Attribute, ast.Subscript, ast.Starred)):
            root = root.value
        if isinstance(root, ast.Name):
            names.add(root.id)
    return names


def reference_arguments(adj):
    """The struct arguments of the function behind ``adj`` that may be declared ``T&``: (C++ type, C++ name) pairs."""
    module = getattr(adj.func, "__module__", "") or ""
    if not module.startswith(MODULE_PREFIXES):
        return []
    written = written_names(adj.tree)
    return [(arg.ctype(), arg.emit()) for arg in adj.args if isinstance(arg.type, _codegen.Struct) and arg.label not in written]


def by_reference(source, arguments):
    """``source`` with each argument declaration ``T var`` of ``arguments`` in its function headers made ``T& var``."""
    for ctype, name in arguments:
        source = re.sub(rf"(?<![\w&:<]){re.escape(ctype)} {re.escape(name)}(?=[,)\n])", f"{ctype}& {name}", source)
    return source


def install():
    """Wrap Warp's ``codegen_func`` (once per process)."""
    generate = _codegen.codegen_func
    if getattr(generate, "warpmedia_reference_arguments", False):
        return

    def codegen_func(adj, c_func_name, device="cpu", *args, **kwargs):
        source = generate(adj, c_func_name, device, *args, **kwargs)
        if device != "cpu":
            return source
        return by_reference(source, reference_arguments(adj))

    codegen_func.warpmedia_reference_arguments = True
    codegen_func.__wrapped__ = generate
    _codegen.codegen_func = codegen_func
