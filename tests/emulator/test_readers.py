"""hil_sim.readers: which registered endpoints are readable, with their data, on real sockets."""

from __future__ import annotations

import os
import socket

import pytest

from hil_sim.readers import Readers


@pytest.fixture
def pairs():
    made = [socket.socketpair() for _ in range(3)]
    yield made
    for a, b in made:
        a.close()
        b.close()


def test_only_the_readable_ones_come_back_with_their_data(pairs):
    readers = Readers()
    for i, (a, _b) in enumerate(pairs):
        readers.register(a, ("kind", i))
    assert readers.select(0.0) == []
    pairs[2][1].send(b"x")
    pairs[0][1].send(b"y")
    ready = readers.select(0.0)
    assert sorted(data for _sock, data in ready) == [("kind", 0), ("kind", 2)]
    assert {sock for sock, _data in ready} == {pairs[0][0], pairs[2][0]}


def test_a_forgotten_one_is_not_waited_on_and_one_is_registered_once(pairs):
    readers = Readers()
    a, b = pairs[0]
    readers.register(a, "a")
    with pytest.raises(KeyError):
        readers.register(a, "again")
    b.send(b"x")
    readers.unregister(a)
    assert readers.select(0.0) == []
    readers.register(a, "back")
    assert readers.select(0.0) == [(a, "back")]


def test_a_bare_fd_is_an_endpoint_too():
    r, w = os.pipe()
    try:
        readers = Readers()
        readers.register(r, "pipe")
        os.write(w, b"x")
        assert readers.select(1.0) == [(r, "pipe")]
        readers.close()
        assert readers.select(0.0) == []
    finally:
        os.close(r)
        os.close(w)
