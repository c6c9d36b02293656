from common.config import from_mapping, load_toml
from master.law_config import ControlLawConfig
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_law_config_is_the_papers_defaults():
    assert from_mapping(ControlLawConfig, load_toml(ROOT / "deploy" / "law.toml")["law"]) == ControlLawConfig()
