"""The README's examples run as written: the kernel example and the host-API example."""

import os
import re
import subprocess
import sys

ROOT = os.path.join(os.path.dirname(__file__), "..")


def run_readme_example(tmp_path, marker, check):
    """Run the README's python block containing ``marker``, followed by the line ``check``."""
    with open(os.path.join(ROOT, "README.md")) as f:
        blocks = re.findall(r"```python\n(.*?)```", f.read(), re.S)
    example = next(b for b in blocks if marker in b)
    script = tmp_path / "example.py"
    script.write_text(example + "\n" + check + "\n")
    subprocess.run([sys.executable, str(script)], check=True, timeout=300)


def test_readme_kernel_example_runs(tmp_path):
    run_readme_example(tmp_path, "@wp.kernel", "assert (pdf.numpy() > 0).all() and (t.numpy() >= 0).all() and (t.numpy() <= 10).all()")


def test_readme_host_api_example_runs(tmp_path):
    # as written, then checked: distances on the segment, with a positive density
    run_readme_example(tmp_path, "ws.sample_distance(", "assert ((t >= 0) & (t <= 10)).all() and (pdf > 0).all()")
