"""Fixtures: the small real peers of peer.py, started and closed per test."""

from __future__ import annotations

import pytest
from pmac_peer import EthernetPeer, MiniPmac, PtyPeer, TcpPeer, UdpPeer


@pytest.fixture
def mini():
    return MiniPmac()


@pytest.fixture
def eth(mini):
    return EthernetPeer(mini)


@pytest.fixture
def tcp_peer(eth):
    server = TcpPeer(eth).start()
    yield server
    server.close()


@pytest.fixture
def udp_peer(eth):
    server = UdpPeer(eth).start()
    yield server
    server.close()


@pytest.fixture
def pty_peer(mini):
    server = PtyPeer(mini).start()
    yield server
    server.close()
