import subprocess
import sys

import pytest

# One process per setting: the allocator's thresholds are process-wide and stay set.
_UPDATES = """
import resource, sys, torch
from backend.learner.config import SACConfig
from backend.learner.memory import keep_freed_memory
from backend.learner.sac import SAC, Batch
if sys.argv[1] == "keep":
    assert keep_freed_memory()
torch.set_num_threads(1)
sac = SAC(39, 4, SACConfig(batch_size=512), torch.device("cpu"), seed=0)
g = torch.Generator().manual_seed(0)
batch = Batch(torch.randn(512, 39, generator=g), torch.rand(512, 4, generator=g) * 2 - 1,
              torch.randn(512, generator=g), torch.randn(512, 39, generator=g), torch.ones(512))
for _ in range(10):
    sac.update(batch)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    sac.update(batch)
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 20)
"""


def _faults_per_update(setting: str) -> float:
    out = subprocess.run(
        [sys.executable, "-c", _UPDATES, setting], capture_output=True, text=True, check=True, timeout=120
    )
    return float(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator thresholds")
def test_sac_updates_reuse_freed_memory_instead_of_faulting_in_fresh_pages() -> None:
    default, kept = _faults_per_update("default"), _faults_per_update("keep")
    # glibc's defaults fault in hundreds of fresh pages per update (each 512x256 activation is
    # 128 of them); with the thresholds raised the freed blocks are reused.
    assert default > 100
    assert kept < default / 4
