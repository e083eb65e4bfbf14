import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture
def fail_noise_case(monkeypatch):
    """Make every simulation of the case with noise sigma 0.1 raise ``FloatingPointError(message)``."""
    import rzda_compare.study.loop as loop

    def install(message):
        real = loop.simulate

        def flaky(*args, **kw):
            if kw["noise"].sigma == 0.1:
                raise FloatingPointError(message)
            return real(*args, **kw)

        monkeypatch.setattr(loop, "simulate", flaky)

    return install


@pytest.fixture
def unrecorded():
    """Make a study folder one written before the checksums: empty case records, no checksums in the manifest."""
    import json

    def strip(folder):
        for done in folder.glob("cases/*/done"):
            done.write_bytes(b"")
        man = folder / "manifest.json"
        data = json.loads(man.read_text())
        data.pop("checksums", None)
        man.write_text(json.dumps(data, indent=2))
        return folder

    return strip
