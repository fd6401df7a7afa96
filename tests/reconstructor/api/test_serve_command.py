"""`g4splat serve` refuses an open bind without API keys."""

from __future__ import annotations

import pytest

from g4splat.cli import main
from g4splat.core.settings import Settings, hash_api_key


def test_serve_on_all_interfaces_without_keys_exits_with_a_reason(monkeypatch, capsys):
    monkeypatch.delenv("G4SPLAT_API_KEYS", raising=False)
    assert main(["serve", "--host", "0.0.0.0"]) == 2
    err = capsys.readouterr().err
    assert "without API keys" in err and "G4SPLAT_API_KEYS" in err and len(err.strip().splitlines()) == 1


def test_settings_accept_an_open_bind_with_keys(monkeypatch):
    monkeypatch.setenv("G4SPLAT_API_KEYS", f"alice:{hash_api_key('k').upper()},bob:{hash_api_key('j')}")
    settings = Settings(host="0.0.0.0")
    assert [k.owner for k in settings.api_keys] == ["alice", "bob"]
    assert settings.owner_for_digest(hash_api_key("k")) == "alice"
    assert settings.owner_for_digest(hash_api_key("nope")) is None


def test_keys_as_json(monkeypatch):
    monkeypatch.setenv("G4SPLAT_API_KEYS", f'[{{"owner": "carol", "sha256": "{hash_api_key("c")}"}}]')
    assert Settings().owner_for_digest(hash_api_key("c")) == "carol"


def test_malformed_keys_are_refused(monkeypatch):
    monkeypatch.setenv("G4SPLAT_API_KEYS", "alice-without-hash")
    with pytest.raises(ValueError):
        Settings()
    monkeypatch.setenv("G4SPLAT_API_KEYS", "alice:abc")
    with pytest.raises(ValueError):
        Settings()
