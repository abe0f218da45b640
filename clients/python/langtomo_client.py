"""Client of `host serve` (langtomo's policy server): openpi's wire, no openpi install needed.

The server speaks openpi's policy-server protocol: a WebSocket, binary msgpack frames with numpy
arrays packed as `openpi_client.msgpack_numpy` packs them, a metadata frame on connect, one
observation dict in and one reply dict out per call, and errors as text frames. So
`openpi_client.websocket_client_policy.WebsocketClientPolicy` works against it as is; this file
is the same thing in ~80 lines for robots that do not want openpi's dependencies.

    from langtomo_client import Client
    c = Client("ws://127.0.0.1:8000")
    print(c.metadata["observation_keys"])
    reply = c.infer({"prompt": "open the drawer", "image": rgb_uint8_hxwx3, "ee_pos": ee_xyz, ...})
    reply["actions"]  # float32 [1, 4]: dx, dy, dz, grip in [-1, 1]

Keys and their meaning: host/SERVE.md.
"""
import functools

import msgpack
import numpy as np
import websockets.sync.client


def pack_array(obj):
    """numpy arrays and scalars as msgpack-numpy maps (openpi's format)."""
    if isinstance(obj, (np.ndarray, np.generic)) and obj.dtype.kind in ("V", "O", "c"):
        raise ValueError(f"unsupported dtype: {obj.dtype}")
    if isinstance(obj, np.ndarray):
        obj = np.ascontiguousarray(obj)
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    return obj


def unpack_array(obj):
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=obj[b"shape"])
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


packb = functools.partial(msgpack.packb, default=pack_array)
unpackb = functools.partial(msgpack.unpackb, object_hook=unpack_array)


class ServerError(RuntimeError):
    """The server refused a message; the text names the problem (the session goes on)."""


class Client:
    """One connection = one session; `reset()` or a new `prompt` starts a new episode."""

    def __init__(self, url="ws://127.0.0.1:8000", timeout=60.0):
        self._ws = websockets.sync.client.connect(url, compression=None, max_size=None, open_timeout=timeout)
        first = self._ws.recv(timeout=timeout)
        if isinstance(first, str):
            self._ws.close()
            raise ServerError(first)
        self.metadata = unpackb(first)

    def infer(self, obs, timeout=60.0):
        """One control step (an observation with `image`), or a reset (without)."""
        self._ws.send(packb(obs))
        reply = self._ws.recv(timeout=timeout)
        if isinstance(reply, str):
            raise ServerError(reply)
        return unpackb(reply)

    def reset(self, prompt, **episode):
        """Starts an episode: `prompt`, and for LTM-H `camera_K`, `world_from_camera`,
        `gripper_ids`, `static_ids` (optional `finger_ids`, `graspable_ids`, `seed`)."""
        return self.infer({"reset": True, "prompt": prompt, **episode})

    def close(self):
        self._ws.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
