"""The writers of a run: the built-ins pass the conformance kit; a third-party writer works from a config."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from hedgehog import registry
from hedgehog.config import parse_config
from hedgehog.errors import ConfigError
from hedgehog.io import checkpoint as ckpt
from hedgehog.runner import resume, run
from hedgehog.testing.writers import check_writer, drive, kit_simulation
from hedgehog.writers import Writer
from hedgehog.writers.checkpoint import Checkpoints
from hedgehog.writers.figures import Figures
from hedgehog.writers.history import HistoryCSV
from hedgehog.writers.vtk import VTKFrames
from tests.configs import die_config
from tests.fakedist import make_dist


def checkpoint_arrays(path: Path) -> object:
    """A checkpoint as its arrays' bytes (the zip archive stores the time it was written).

    ``checkpoint.prev.npz`` is the checkpoint written before the last one, so with it where
    the first run stopped: it only has to be an intact checkpoint.
    """
    if path.suffix != ".npz":
        return path.read_bytes()
    ck = ckpt.load(path)
    if path.name == ckpt.PREVIOUS:
        return "an intact checkpoint"
    return {k: v.tobytes() for k, v in ck.arrays.items()}


@pytest.mark.parametrize("factory", [lambda: VTKFrames(period=7),
                                     lambda: VTKFrames(period=1, compression="zlib"),
                                     lambda: HistoryCSV(period=3), HistoryCSV, lambda: Checkpoints(period=4),
                                     lambda: Checkpoints(period=0), Figures],
                         ids=["vtk-7", "vtk-1-zlib", "history-3", "history", "checkpoint-4", "checkpoint-0",
                              "figures"])
def test_builtin_writers_pass_the_conformance_kit(factory) -> None:
    check_writer(factory, read=checkpoint_arrays)


def test_builtin_writers_are_registered_by_name() -> None:
    assert registry.names("writer") == ["checkpoint", "figures", "history", "vtk"]
    assert registry.load_class("writer", "vtk") is VTKFrames
    assert registry.create("writer", "history", period=5).period == 5


class Forgetful(Writer):
    """Appends a line per write and never trims on resume (the bug the kit must catch)."""

    period = 2

    def open(self, sim, out_dir: Path) -> None:
        self.path = Path(out_dir) / "log.txt"

    def write(self, sim) -> None:
        with open(self.path, "a") as fh:
            fh.write(f"{sim.timestep}\n")


def test_the_kit_catches_a_writer_that_does_not_trim_on_resume() -> None:
    with pytest.raises(AssertionError, match=r"check_resume_continues: .*log\.txt differs"):
        check_writer(Forgetful)


def test_drive_writes_initial_periodic_and_final_states(tmp_path: Path) -> None:
    w = Forgetful()
    w.path = tmp_path / "log.txt"
    drive([w], kit_simulation(), tmp_path, 5)
    assert (tmp_path / "log.txt").read_text().split() == ["0", "2", "4", "5"]


WRITER = '''
    from pathlib import Path

    import attrs

    from hedgehog.writers import Writer, check_period


    @attrs.define
    class PunchLog(Writer):
        """Punch height (m) per line (test fixture)."""

        period: int = attrs.field(default=4, converter=check_period)
        label: str = "punch"

        def open(self, sim, out_dir):
            self.path = Path(out_dir) / "punch.txt"
            self.fresh = True

        def resume(self, step):
            lines = self.path.read_text().splitlines()
            kept = [ln for ln in lines if int(ln.split()[0]) < step or (int(ln.split()[0]) == step
                                                                         and step % self.period == 0)]
            self.path.write_text("".join(ln + "\\n" for ln in kept))
            self.fresh = False

        def write(self, sim):
            from hedgehog import measures

            if self.fresh:
                self.path.write_text("")
                self.fresh = False
            with open(self.path, "a") as fh:
                fh.write(f"{sim.timestep} {self.label} {measures.punch_position(sim)!r}\\n")
'''


def punch_config(formats: list[str], **output: object) -> dict:
    data = tomllib.loads(die_config(output=""))
    data["output"].update(formats=formats, **output)
    return data


def test_a_third_party_writer_is_usable_from_a_config_and_resumes(site: Path, tmp_path: Path) -> None:
    make_dist(site, "fake-punchlog", "1.2", {"hedgehog.writers": {"punchlog": "fake_punchlog:PunchLog"}},
              {"fake_punchlog": WRITER})
    cfg = parse_config(punch_config(["history", "punchlog"], punchlog={"period": 3, "label": "top"}))
    assert dict(cfg.output.writers["punchlog"]) == {"period": 3, "label": "top"}
    whole = run(cfg, tmp_path / "whole", progress=False)
    lines = (tmp_path / "whole" / "punch.txt").read_text().splitlines()
    assert lines[0].startswith("0 top ") and lines[1].startswith("3 top ")
    assert int(lines[-1].split()[0]) == whole.sim.timestep
    run(cfg, tmp_path / "split", progress=False, max_steps=100)
    resume(tmp_path / "split", progress=False)
    for name in ("punch.txt", "history.csv"):
        assert (tmp_path / "whole" / name).read_bytes() == (tmp_path / "split" / name).read_bytes()
    info = json.loads((tmp_path / "whole" / "run.json").read_text())
    assert info["provenance"]["writers"]["punchlog"] == {
        "kind": "writer", "name": "punchlog", "distribution": "fake-punchlog", "version": "1.2",
        "class": "fake_punchlog:PunchLog"}
    assert info["config"]["output"]["writers"]["punchlog"] == {"period": 3, "label": "top"}


@pytest.mark.parametrize(("formats", "output", "key", "message"), [
    (["vtk", "nope"], {}, "output.formats[1]", "one of ['checkpoint', 'figures', 'history', 'vtk']"),
    (["figures"], {}, "output.formats", "add 'history'"),
    (["vtk"], {"vtk": {"period": 0}}, "output.vtk.period", "must be an integer >= 1"),
    (["vtk"], {"vtk": {"compression": "gzip"}}, "output.vtk.compression", "must be one of"),
    (["vtk"], {"vtk": {"periode": 5}}, "output.vtk.periode", "unknown parameter of writer 'vtk'"),
    (["vtk"], {"vtk": {"period": 5}, "frame_period": 5}, "output.vtk.period", "also as output.frame_period"),
    (["history"], {"vtk": {"period": 5}}, "output.vtk", "unknown key"),
    (["history"], {"checkpoint": {"period": -1}}, "output.checkpoint.period", "must be an integer >= 0"),
    (["history"], {"history": 3}, "output.history", "must be a table"),
    (["history"], {"checkpoint": {"interval": -1}}, "output.checkpoint.interval", "seconds >= 0"),
    (["history"], {"checkpoint_interval": -1}, "output.checkpoint_interval", ">= 0"),
])
def test_writer_errors_name_the_key(formats, output, key, message) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config(punch_config(formats, **output))
    assert exc.value.field == key and message in str(exc.value), str(exc.value)


def test_writer_tables_and_shorthands_give_the_same_parameters() -> None:
    a = parse_config(punch_config(["vtk", "history"], frame_period=20, vtk_compression="zlib",
                                  history_period=4, checkpoint_period=50, checkpoint_interval=90))
    b = parse_config(punch_config(["vtk", "history"], vtk={"period": 20, "compression": "zlib"},
                                  history={"period": 4}, checkpoint={"period": 50, "interval": 90}))
    assert a.output.writers == b.output.writers
    assert dict(b.output.writers) == {"vtk": {"period": 20, "compression": "zlib"}, "history": {"period": 4},
                                      "checkpoint": {"period": 50, "interval": 90}}
    assert (b.output.frame_period, b.output.history_period, b.output.checkpoint_period,
            b.output.vtk_compression) == (20, 4, 50, "zlib")
    assert list(parse_config(punch_config(["checkpoint", "history"])).output.writers) == ["checkpoint",
                                                                                          "history"]


def test_the_kit_catches_a_writer_whose_check_cries_wolf_or_hides_files() -> None:
    from hedgehog.testing.writers import check_finds_no_damage
    from hedgehog.writers import Damage
    from hedgehog.writers.history import HistoryCSV

    class Alarmist(HistoryCSV):
        def check(self, step):
            return [Damage(self._path, "looks odd", "nothing")]

    class Hider(HistoryCSV):
        def files(self):
            return ("other.csv",)

    with pytest.raises(AssertionError, match=r"found .*looks odd"):
        check_finds_no_damage(lambda: Alarmist(period=3))
    with pytest.raises(AssertionError, match=r"made \['history.csv'\], which files\(\) does not name"):
        check_finds_no_damage(lambda: Hider(period=3))
