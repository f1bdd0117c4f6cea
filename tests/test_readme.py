"""The README's examples run as written: the kernel example and the host-API example."""

import os
import re
import subprocess
import sys

ROOT = os.path.join(os.path.dirname(__file__), "..")


def test_readme_kernel_example_runs(tmp_path):
    with open(os.path.join(ROOT, "README.md")) as f:
        blocks = re.findall(r"```python\n(.*?)```", f.read(), re.S)
    example = next(b for b in blocks if "@wp.kernel" in b)
    script = tmp_path / "example.py"
    script.write_text(example + "\nassert (pdf.numpy() > 0).all() and (t.numpy() >= 0).all() and (t.numpy() <= 10).all()\n")
    subprocess.run([sys.executable, str(script)], check=True, timeout=300)


def test_readme_host_api_example_runs(tmp_path):
    with open(os.path.join(ROOT, "README.md")) as f:
        blocks = re.findall(r"```python\n(.*?)```", f.read(), re.S)
    example = next(b for b in blocks if "ws.sample_distance(" in b)
    script = tmp_path / "host_example.py"
    # as written, then checked: distances on the segment, with a positive density
    script.write_text(example + "\nassert ((t >= 0) & (t <= 10)).all() and (pdf > 0).all()\n")
    subprocess.run([sys.executable, str(script)], check=True, timeout=300)
