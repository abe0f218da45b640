"""Checks the Python client against a running `host serve --policy ltm-s` (the Rust test
`host/tests/serve.rs::the_python_client_drives_the_server` starts one and runs this):
metadata, an episode of steps, a named error for a bad key, and the session going on after it.

    python3 clients/python/check_client.py ws://127.0.0.1:PORT
"""
import sys

import numpy as np

from langtomo_client import Client, ServerError


def main(url):
    with Client(url) as c:
        m = c.metadata
        assert m["policy"] == "ltm-s", m
        assert m["action_space"]["shape"] == [1, 4], m["action_space"]
        assert "image" in m["observation_keys"]["step"], m["observation_keys"]
        rgb = np.full((120, 160, 3), 80, np.uint8)  # any size: the server crops and resizes
        ee = np.array([0.0, 0.4, 0.2], np.float32)
        forecasts = 0
        for t in range(12):
            r = c.infer({"prompt": "open the drawer", "image": rgb, "ee_pos": ee, "seed": np.int64(7)})
            a = r["actions"]
            assert a.shape == (1, 4) and a.dtype == np.float32 and np.all(np.abs(a) <= 1), a
            assert r["fault"] is None, r["fault"]
            forecasts += bool(r["forecast"])
        assert forecasts == 2, forecasts  # k = 10: steps 0 and 10
        try:
            c.infer({"image": rgb.astype(np.float32), "ee_pos": ee})
            raise AssertionError("a float image was accepted")
        except ServerError as e:
            assert "`image`: expected uint8" in str(e), e
        r = c.infer({"image": rgb, "ee_pos": ee, "return_motion": True})
        assert r["motion"].shape == (2, 64, 64), r["motion"].shape
        r = c.reset("close the drawer", seed=1)
        assert r["reset"] is True and r["episode"] == 2, r
    print("python client: ok")


if __name__ == "__main__":
    main(sys.argv[1])
