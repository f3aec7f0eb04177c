"""The layer rule, enforced: import-linter's contracts in .importlinter hold for the whole tree.

- swarm_sim.tools may import swarm_sim.ros, and swarm_sim.ros swarm_sim.core, never the reverse;
- swarm_sim.core imports no rclpy and no message package;
- the policies and the GNN import no rclpy;
- the controller nodes import no training code.
"""

from pathlib import Path
import shutil
import subprocess

import pytest


ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / '.importlinter'


def lint_imports(config, tmp_path):
    exe = shutil.which('lint-imports')
    if exe is None:
        pytest.fail('lint-imports is not installed: import-linter is pinned in '
                    'requirements/python.txt')
    return subprocess.run([exe, '--config', str(config), '--no-cache'], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)


def test_every_layer_contract_is_kept(tmp_path):
    result = lint_imports(CONFIG, tmp_path)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    kept = [line for line in result.stdout.splitlines() if line.endswith(' KEPT')]
    assert len(kept) == CONFIG.read_text().count('[importlinter:contract:'), result.stdout


def test_a_contract_that_the_code_breaks_is_reported(tmp_path):
    # The linter really reads the imports: the core does import numpy, so forbidding it fails.
    config = tmp_path / 'broken.ini'
    config.write_text(CONFIG.read_text() + '''
[importlinter:contract:core-without-numpy]
name = a deliberately broken contract
type = forbidden
source_modules =
    swarm_sim.core.physics
forbidden_modules =
    numpy
''')
    result = lint_imports(config, tmp_path)
    assert result.returncode != 0
    assert 'a deliberately broken contract BROKEN' in result.stdout
    assert 'swarm_sim.core.physics is not allowed to import numpy' in result.stdout
