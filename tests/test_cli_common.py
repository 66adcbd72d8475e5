"""The sub-CLIs share ``modrob_drake.cli_common``; only the entry point imports ``modrob_drake.cli``."""

import ast
from pathlib import Path

import modrob_drake
from modrob_drake import cli, cli_common

PKG = Path(modrob_drake.__file__).parent


def _imports_cli(path: Path) -> bool:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    rel = path.relative_to(PKG).parts
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            if any(a.name == "modrob_drake.cli" for a in node.names):
                return True
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level == 0 and mod == "modrob_drake.cli":
                return True
            if node.level > 0:
                base = list(rel[:-1])[: len(rel) - node.level]
                target = ".".join(["modrob_drake", *base] + ([mod] if mod else []))
                if target == "modrob_drake.cli" or (
                        target == "modrob_drake" and any(a.name == "cli" for a in node.names)):
                    return True
    return False


def test_no_module_imports_the_entry_point():
    offenders = [str(p.relative_to(PKG)) for p in PKG.rglob("*.py")
                 if p.name != "__main__.py" and _imports_cli(p)]
    assert offenders == []


def test_entry_point_reexports_the_shared_names():
    assert cli.CliError is cli_common.CliError
    assert cli.repo_root() == cli_common.repo_root()
    assert cli_common.EXIT_BAD_INPUT == 2 and cli_common.EXIT_FAILED == 1
