import pytest

from mjquad.core.errors import ConfigError
from mjquad.core.registry import Registry


def test_register_get_and_errors_name_the_key_and_the_accepted_names():
    r = Registry("controller", "controller")
    r.register("thesis", 1)

    @r.register("predictor")
    def make():
        return 2

    assert r.get("thesis") == 1 and r.get("predictor") is make
    assert r.names() == ("thesis", "predictor") and "thesis" in r and "x" not in r
    with pytest.raises(ConfigError, match=r"controller = 'nope': unknown controller; expected one of thesis, predictor"):
        r.get("nope")
    with pytest.raises(ConfigError, match="already registered"):
        r.register("thesis", 3)
    r.register("thesis", 3, replace=True)
    assert r.get("thesis") == 3
    with pytest.raises(ConfigError, match="lower-case"):
        r.register("Bad Name", 4)
    r.unregister("predictor")
    assert r.names() == ("thesis",)
