"""Struct arguments by reference (warpmedia/warp_codegen.py): the same values, and the copy where a function writes.

The functions below are compiled with this test module among warpmedia's (monkeypatched
``MODULE_PREFIXES``): one only reads its struct argument, one writes a field of it, one
rebinds it in a loop. Written arguments must keep by-value semantics (the caller's value
unchanged), and the read-only one must really be declared by reference in the generated
C++, or the speed-up is gone without a sound.
"""

import ast
import glob
import os
import re
import textwrap

import numpy as np
import warp as wp

import warp._src.codegen as warp_codegen_internals

from warpmedia import warp_codegen


@wp.struct
class Pair:
    a: wp.float32
    b: wp.float32


@wp.func
def read_pair(p: Pair) -> wp.float32:
    return p.a + 10.0 * p.b


@wp.func
def bump_field(p: Pair) -> wp.float32:
    p.a = p.a + 1.0
    return p.a


@wp.func
def rebind_in_loop(p: Pair, n: int) -> wp.float32:
    total = wp.float32(0.0)
    for i in range(n):
        q = Pair()
        q.a = p.a + 1.0
        q.b = p.b
        p = q
        total = total + p.a
    return total


@wp.kernel(enable_backward=False, module="unique")
def pair_kernel(out: wp.array(dtype=wp.float32)):
    p = Pair()
    p.a = 1.0
    p.b = 2.0
    out[0] = bump_field(p)
    out[1] = p.a  # bump_field wrote its own copy
    out[2] = rebind_in_loop(p, 3)  # 2 + 3 + 4
    out[3] = p.a
    out[4] = read_pair(p)


def test_written_names_are_the_roots_of_stores():
    tree = ast.parse(textwrap.dedent("""
        def f(a, b, c, d, e):
            a.x = 1.0
            b[0] += 2.0
            c.v[1] = 3.0
            x = d.y
            for e in range(3):
                pass
    """))
    assert warp_codegen.written_names(tree) & {"a", "b", "c", "d", "e"} == {"a", "b", "c", "e"}


def test_by_reference_rewrites_only_the_declaration():
    source = "static float f(\n    Pair_1 var_p,\n    Pair_1 var_q)\n{\n    Pair_1 var_p2;\n    var_p2 = var_p;\n"
    out = warp_codegen.by_reference(source, [("Pair_1", "var_p")])
    assert "    Pair_1& var_p,\n" in out and "    Pair_1 var_q)" in out and "    Pair_1 var_p2;" in out
    assert warp_codegen.by_reference(out, [("Pair_1", "var_p")]) == out  # once only


def test_struct_arguments_keep_their_values_and_copies(monkeypatch):
    monkeypatch.setattr(warp_codegen, "MODULE_PREFIXES", warp_codegen.MODULE_PREFIXES + (__name__,))
    warp_codegen.install()
    assert getattr(warp_codegen_internals.codegen_func, "warpmedia_reference_arguments", False)
    out = wp.zeros(5, dtype=wp.float32, device="cpu")
    wp.launch(pair_kernel, dim=1, inputs=[out], device="cpu")
    np.testing.assert_array_equal(out.numpy(), [2.0, 1.0, 9.0, 1.0, 21.0])

    module = pair_kernel.module
    folder = os.path.join(wp.config.kernel_cache_dir, module.get_module_identifier(1))
    sources = glob.glob(os.path.join(folder, "*.cpp"))
    # Warp writes a module's C++ into its cache folder before it compiles it
    assert sources, f"no generated source in {folder}"
    text = open(sources[0]).read()

    def header(name):
        found = re.search(rf"static [\w:<>, ]+ {name}_\w*\(([^)]*)\)", text)
        assert found, f"no forward function {name} in the generated source"
        return found.group(1)

    assert "& var_p" in header("read_pair")
    assert "& var_p" not in header("bump_field") and "& var_p" not in header("rebind_in_loop")
