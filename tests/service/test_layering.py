import subprocess
import sys


def test_the_api_process_imports_no_worker() -> None:
    """The API serves requests; claiming, training and rendering runs live in the worker."""
    code = (
        "import sys, backend.service.app\n"
        "bad = sorted(m for m in sys.modules if m.startswith('backend.worker'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", out.stdout
