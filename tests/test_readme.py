"""The README's examples run as written: the kernel example and the host-API example."""

import os
import re
import subprocess
import sys

ROOT = os.path.join(os.path.dirname(__file__), "..")


def run_readme_example(tmp_path, marker, check):
    """Run the README's python block containing ``marker``, followed by the line ``check``; returns the run."""
    with open(os.path.join(ROOT, "README.md")) as f:
        blocks = re.findall(r"```python\n(.*?)```", f.read(), re.S)
    example = next(b for b in blocks if marker in b)
    script = tmp_path / "example.py"
    script.write_text(example + "\n" + check + "\n")
    return subprocess.run([sys.executable, str(script)], check=True, timeout=900, capture_output=True, text=True)


def test_readme_kernel_example_runs(tmp_path):
    run_readme_example(tmp_path, "@wp.kernel", "assert (pdf.numpy() > 0).all() and (t.numpy() >= 0).all() and (t.numpy() <= 10).all()")


def test_readme_host_api_example_runs(tmp_path):
    # as written, then checked: distances on the segment, with a positive density; and quiet, as the README says
    # library use is (it printed Warp's banner, its module-load line and the CUDA driver warning)
    r = run_readme_example(tmp_path, "ws.sample_distance(", "assert ((t >= 0) & (t <= 10)).all() and (pdf > 0).all()")
    assert r.stdout == "" and r.stderr == "", (r.stdout, r.stderr)


def test_the_readme_documents_every_render_option_and_merge():
    # a new user found --scheduler, --tiles, --samples, --pixels and merge nowhere in it
    help_text = subprocess.run([sys.executable, "-m", "warpmedia", "render", "--help"], capture_output=True, text=True, timeout=900).stdout
    options = set(re.findall(r"(?<![\w-])(--[a-z][a-z-]+)", help_text)) - {"--help"}
    with open(os.path.join(ROOT, "README.md")) as f:
        readme = f.read()
    missing = sorted(o for o in options if o not in readme)
    assert len(options) > 15 and not missing, missing
    for text in ("warpmedia merge", "docs/distributed.md", "SIGTERM"):
        assert text in readme, text
