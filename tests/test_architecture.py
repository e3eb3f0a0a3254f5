"""The pure layers (model, codecs, drivers, emulators, state machine, bag core) never need ROS."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {
    'jamming_control': ROOT / 'src/jamming_control/jamming_control',
    'jamming_sim': ROOT / 'src/jamming_sim/jamming_sim',
}
# The only subpackages allowed to talk to ROS: the nodes and the CLI's ROS client.
ROS_FACING = {'nodes', 'cli'}


def pure_modules() -> list[str]:
    modules = []
    for package, folder in PACKAGES.items():
        for path in sorted(folder.rglob('*.py')):
            relative = path.relative_to(folder)
            if relative.parts[0] in ROS_FACING:
                continue
            parts = [package, *relative.with_suffix('').parts]
            if parts[-1] == '__init__':
                parts.pop()
            modules.append('.'.join(parts))
    return modules


def imported_names(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split('.')[0])
    return names


BLOCKER = """
import importlib, importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'jamming_interfaces'):
            raise ImportError(f'{name} is blocked: pure modules must not import ROS')
        return None
sys.meta_path.insert(0, Block())
for module in sys.argv[1:]:
    importlib.import_module(module)
print(len(sys.argv) - 1)
"""


def test_the_pure_module_list_covers_the_model_codecs_and_state_machine() -> None:
    modules = pure_modules()
    assert 'jamming_control.errors' in modules
    assert 'jamming_sim.errors' in modules
    assert not any('.nodes' in module for module in modules)


def test_every_pure_module_imports_with_rclpy_blocked() -> None:
    modules = pure_modules()
    env_path = f"{ROOT / 'src/jamming_control'}:{ROOT / 'src/jamming_sim'}"
    result = subprocess.run(
        [sys.executable, '-c', BLOCKER, *modules], check=False, capture_output=True, text=True,
        env={'PYTHONPATH': env_path, 'PATH': '/usr/bin:/bin', 'MPLBACKEND': 'Agg'}, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(len(modules))


def test_the_blocker_really_refuses_rclpy() -> None:
    result = subprocess.run([sys.executable, '-c', BLOCKER, 'rclpy'], check=False,
                            capture_output=True,
                            text=True, timeout=60)
    assert result.returncode != 0
    assert 'rclpy is blocked: pure modules must not import ROS' in result.stderr


def test_no_pure_source_file_names_rclpy_in_an_import() -> None:
    offenders = []
    for folder in PACKAGES.values():
        for path in folder.rglob('*.py'):
            if path.relative_to(folder).parts[0] in ROS_FACING:
                continue
            if imported_names(path) & {'rclpy', 'jamming_interfaces', 'rosidl_runtime_py'}:
                offenders.append(str(path.relative_to(ROOT)))
    assert offenders == []
