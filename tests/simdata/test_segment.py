"""simdata.segment: the drive, rig and renderer of a segment, as `simdata generate` writes it and as the
render benchmarks call it (real SUMO + real Mitsuba, tiny images)."""

from simdata import config
from simdata.generate import GenerateJob, generate
from simdata.segment import drive_segment, segment_inputs, segment_renderer, segment_rig

from .conftest import rendered_tiny_preset

PRESET = '[rig]\nimage_size = [96, 54]\n[render]\nspp = 1\nmax_depth = 1\n[appearance]\nlook = "randomised"\n'


def test_the_segment_renderer_renders_what_generate_writes(tmp_path):
    preset = rendered_tiny_preset(tmp_path / "tiny_rendered.toml", PRESET)
    job = GenerateJob(scene=str(preset), out=tmp_path / "out", split="train", frames=1, segments=1, seed=4)
    generate(job, progress=False)
    written_by_generate = tmp_path / "out" / "train" / "00000"

    cfg = config.load_scene(job.scene)
    _, seed, params, _ = segment_inputs(job, cfg, 0)
    sumo = tmp_path / "sumo"
    sumo.mkdir()
    net, roadmap, frames = drive_segment(job, cfg, params, seed, 0, sumo)
    rig = segment_rig(job, cfg, seed)
    sr = segment_renderer(job, cfg, net, roadmap, rig, seed)
    assert sr.world.appearance.varied and sr.camera_metadata()  # the preset's look
    assert (sr.rig.front.width, sr.rig.front.height) == (96, 54)
    files = sr.write(tmp_path / "again", frames[0].timestamp, sr.render_frame(frames[0]))
    sr.close()
    assert len(files) == 3 * len(rig.cameras)
    for path in files:  # the same bytes as the segment generate wrote
        assert path.read_bytes() == (written_by_generate / path.relative_to(tmp_path / "again")).read_bytes()

    plain = segment_renderer(job, cfg, net, roadmap, rig, seed, look=config.load_look("plain"), threads=1)
    assert not plain.world.appearance.varied and plain.camera_metadata() == {}  # the look given in its place
    plain.close()
