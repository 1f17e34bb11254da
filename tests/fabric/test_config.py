import pytest

from soccer.fabric.config import ConfigError, ServiceSettings, load_settings


class DemoSettings(ServiceSettings):
    period_ms: float = 16.7
    name: str = "x"


def test_precedence_cli_over_env_over_file(tmp_path, monkeypatch):
    f = tmp_path / "c.toml"
    f.write_text('period_ms = 10.0\nname = "file"\n[demo]\nname = "section"\n')
    assert load_settings(DemoSettings, f).name == "file"
    assert load_settings(DemoSettings, f, section="demo").name == "section"
    monkeypatch.setenv("SOCCER_NAME", "env")
    s = load_settings(DemoSettings, f, section="demo")
    assert (s.name, s.period_ms) == ("env", 10.0)
    assert load_settings(DemoSettings, f, name="cli").name == "cli"
    assert load_settings(DemoSettings, f, name=None).name == "env"


def test_bad_value_and_bad_file_fail_fast_with_the_field(tmp_path):
    with pytest.raises(ConfigError) as e:
        load_settings(DemoSettings, period_ms="fast")
    assert "period_ms" in e.value.message
    bad = tmp_path / "bad.toml"
    bad.write_text("this is = = not toml")
    with pytest.raises(ConfigError) as e:
        load_settings(DemoSettings, bad)
    assert "bad.toml" in e.value.message


def test_control_actuation_delay_setting() -> None:
    from soccer.control.settings import ControlSettings

    lp = ControlSettings(actuation_delay_ms=5.0).loop_params()
    assert lp.control is not None and abs(lp.control.actuation_delay_s - 0.005) < 1e-12
    with pytest.raises(ValueError, match="actuation_delay_ms"):
        ControlSettings(actuation_delay_ms=20.0).loop_params()  # >= one 16.7 ms period
