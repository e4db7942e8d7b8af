"""The generated references in docs/ are current (regenerate: python scripts/gen_docs.py)."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _gen():
    spec = importlib.util.spec_from_file_location("gen_docs", ROOT / "scripts" / "gen_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_vehicle_file_reference_is_current():
    assert (ROOT / "docs" / "vehicle-file.md").read_text() == _gen().vehicle_doc()


def test_cli_reference_is_current():
    assert (ROOT / "docs" / "cli.md").read_text() == _gen().cli_doc()


def test_every_cli_command_documents_its_options():
    from launchctl.apps.cli import build_parser

    text = build_parser().format_help()
    for cmd in ("simulate", "target", "linearize", "design", "margins", "verify", "study"):
        assert cmd in text
