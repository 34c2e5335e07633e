import pytest

import gaitcast  # noqa: F401  (telemetry off before anything loads onnxruntime)


from linktest_util import wait_for  # noqa: F401  (tests/link is on sys.path under pytest)


@pytest.fixture
def pty_path(tmp_path):
    return str(tmp_path / "exo")


@pytest.fixture
def uart_sim(pty_path):
    from gaitcast_sim import Simulator

    sims = []

    def make(**kw):
        sim = Simulator("uart", pty_link=pty_path, **kw).start()
        sims.append(sim)
        return sim

    yield make
    for s in sims:
        s.stop()


@pytest.fixture
def link_for():
    from gaitcast.link import open_link

    links = []

    def make(spec, **kw):
        link = open_link(spec, **kw)
        links.append(link)
        return link

    yield make
    for link in links:
        link.close()
