"""The LSL bridges' pure rules: each mocap app's channel layout as its source code builds it
(see genu/lsl/channels.py for where each comes from), units, occlusion, the force layouts,
the plate equations, the axes, and seq numbering from time stamps."""

import math
import unittest

import contextlib
import io

from genu import wire
import pylsl

from genu.lsl.bridge_in import EmgInput, ForceInput, Stream, _Input, _Numbering
from genu.lsl.streams import channels_of
from genu.lsl.channels import (
    Channel,
    ChannelError,
    cop_from_moments,
    parse_emg,
    parse_forces,
    parse_markers,
    to_z_up,
)

NAN = float("nan")


def qualisys(markers, bodies=()):
    chans = []
    for m in markers:
        for a in "XYZ":
            chans.append(Channel(label=f"{m}_{a}", type=f"Position{a}", unit="meters", marker=m))
    for b in bodies:
        for a in "XYZ":
            chans.append(Channel(label=f"{b}_{a}", type=f"Position{a}", unit="meters", object=b))
        for a in "PRH":
            chans.append(Channel(label=f"{b}_{a}", type=f"Orientation{a}", unit="degrees", object=b))
    return chans


class Markers(unittest.TestCase):
    def test_qualisys_markers_in_meters_with_nan_for_occlusion_and_bodies_left_out(self):
        m = parse_markers(qualisys(["RASI", "LASI"], bodies=["Pelvis"]), "Qualisys")
        self.assertEqual(m.names, ["RASI", "LASI"])
        self.assertEqual(len(m.skipped), 6)
        sample = [0.1, 0.2, 0.9, NAN, NAN, NAN] + [0.0] * 6
        self.assertEqual(m.positions(sample), [(0.1, 0.2, 0.9), None])

    def test_optitrack_v1_millimeters_and_undelivered_zeros(self):
        chans = []
        for n in ("a", "b"):
            for ax in "XYZ":
                chans.append(Channel(label=f"{n}_{ax}", type=f"Position{ax}", unit="millimeters", marker=n))
        m = parse_markers(chans, "NaturalPoint")
        p = m.positions([100.0, 200.0, 900.0, 0.0, 0.0, 0.0])
        self.assertEqual(p[0], (0.1, 0.2, 0.9))
        self.assertIsNone(p[1])

    def test_vicon_labels_with_a_valid_channel_and_the_subject_prefix(self):
        chans = []
        for n in ("RASI", "LASI"):
            for ax in "XYZ":
                chans.append(Channel(label=f"Pat01:{n}:{ax}", unit="mm"))
            chans.append(Channel(label=f"Pat01:{n}:Valid", unit="bool"))
        m = parse_markers(chans)
        self.assertEqual(m.names, ["RASI", "LASI"])
        p = m.positions([1.0, 2.0, 3.0, 1.0, 4.0, 5.0, 6.0, 0.0])
        self.assertEqual(p[0], (0.001, 0.002, 0.003))
        self.assertIsNone(p[1], "Valid 0 is an occluded marker")

    def test_two_subjects_keep_their_prefixes(self):
        chans = [Channel(label=f"{s}:RASI:{a}", unit="mm") for s in ("A", "B") for a in "XYZ"]
        self.assertEqual(parse_markers(chans).names, ["A:RASI", "B:RASI"])

    def test_phasespace_confidence_at_or_below_zero_is_not_seen(self):
        chans = [Channel(label=f"m0_{a}", unit="meters") for a in "XYZ"]
        chans.append(Channel(label="m0_Conf", type="Confidence"))
        chans.append(Channel(label="TriggerTTL", type="Trigger", unit="boolean"))
        m = parse_markers(chans)
        self.assertIsNone(m.positions([1.0, 1.0, 1.0, -1.0, 0.0])[0])
        self.assertIsNotNone(m.positions([1.0, 1.0, 1.0, 3.0, 0.0])[0])

    def test_a_stream_without_units_needs_one_and_an_unknown_unit_is_refused(self):
        chans = [Channel(label=f"m_{a}") for a in "XYZ"]
        with self.assertRaisesRegex(ChannelError, "--marker-unit"):
            parse_markers(chans)
        self.assertEqual(parse_markers(chans, default_unit="cm").scale, [0.01])
        with self.assertRaisesRegex(ChannelError, "furlongs"):
            parse_markers([Channel(label=f"m_{a}", unit="furlongs") for a in "XYZ"])

    def test_a_marker_without_all_three_axes_is_named(self):
        with self.assertRaisesRegex(ChannelError, "'m' has no Z"):
            parse_markers([Channel(label=f"m_{a}", unit="m") for a in "XY"])
        with self.assertRaisesRegex(ChannelError, "no marker position"):
            parse_markers([Channel(label="Trig")])

    def test_a_marker_named_like_an_axis_is_not_split(self):
        chans = [Channel(label="RKNX", type=f"Position{a}", unit="m") for a in "XYZ"]
        self.assertEqual(parse_markers(chans).names, ["RKNX"])

    def test_y_up_labs_turn_to_z_up_as_genus_file_readers_do(self):
        self.assertEqual(to_z_up((1.0, 2.0, 3.0), "y"), (1.0, -3.0, 2.0))
        self.assertEqual(to_z_up((1.0, 2.0, 3.0), "z"), (1.0, 2.0, 3.0))


class Forces(unittest.TestCase):
    def test_genus_layout_force_cop_and_free_moment_per_plate(self):
        chans = []
        for k in (1, 2):
            chans += [Channel(label=f"F{a}{k}", unit="N") for a in "xyz"]
            chans += [Channel(label=f"COP{a}{k}", unit="mm") for a in "xyz"]
            chans.append(Channel(label=f"Tz{k}", unit="N*m"))
        plates = parse_forces(chans)
        self.assertEqual([p.number for p in plates], [1, 2])
        self.assertEqual(plates[1].force, (7, 8, 9))
        self.assertEqual(plates[0].cop_scale, 1e-3)
        self.assertEqual(plates[1].free_moment, 13)

    def test_amti_force_and_moment_with_a_trigger_channel(self):
        chans = [Channel(label=f"F{a}1", type=f"Force{a.upper()}") for a in "xyz"]
        chans += [Channel(label=f"M{a}1", type=f"Momentum{a.upper()}") for a in "xyz"]
        chans.append(Channel(label="Trig", type="Trigger"))
        (p,) = parse_forces(chans)
        self.assertEqual(p.moment, (3, 4, 5))
        self.assertIsNone(p.cop)

    def test_a_plate_with_neither_cop_nor_moments_is_refused(self):
        with self.assertRaisesRegex(ChannelError, "cannot place"):
            parse_forces([Channel(label=f"F{a}1") for a in "xyz"])

    def test_the_plate_equations_recover_the_cop_and_free_moment(self):
        # A force at a known COP with a known free moment, moments taken about an origin
        # 40 mm below the surface: the equations give both back.
        f = (30.0, -20.0, 700.0)
        cop = (0.21, 0.35, 0.0)
        tz = 1.5
        o = (0.2, 0.3, -0.04)
        d = tuple(c - oo for c, oo in zip(cop, o))
        m = (
            d[1] * f[2] - d[2] * f[1],
            d[2] * f[0] - d[0] * f[2],
            d[0] * f[1] - d[1] * f[0] + tz,
        )
        got_cop, got_tz = cop_from_moments(f, m, o, 0.0)
        for a, b in zip(got_cop, cop):
            self.assertAlmostEqual(a, b, places=12)
        self.assertAlmostEqual(got_tz, tz, places=12)
        self.assertIsNone(cop_from_moments((0.0, 0.0, 0.0), m, o, 0.0))
        self.assertIsNone(cop_from_moments((1.0, 1.0, math.nan), m, o, 0.0))


class Numbering(unittest.TestCase):
    def test_missing_samples_of_a_regular_stream_skip_seqs(self):
        n = _Numbering(100.0, 1.0)
        seqs = [n.next(t) for t in (0, 10_000_000, 20_000_000, 50_000_000, 60_100_000)]
        self.assertEqual(seqs, [0, 1, 2, 5, 6])
        self.assertEqual(n.missing, 2)

    def test_an_irregular_stream_counts_one_by_one(self):
        n = _Numbering(0.0, 1.0)
        self.assertEqual([n.next(t) for t in (0, 10, 5_000_000_000)], [0, 1, 2])

    def test_a_pause_is_counted_as_a_pause_not_as_lost_samples(self):
        # A 1 kHz source stopped for 72 s: one seq on, one pause, nothing missing.
        n = _Numbering(1000.0, 1.0)
        seqs = [n.next(t) for t in (0, 1_000_000, 72_001_000_000, 72_002_000_000)]
        self.assertEqual(seqs, [0, 1, 2, 3])
        self.assertEqual((n.missing, n.pauses), (0, 1))
        self.assertAlmostEqual(n.paused_s, 72.0)


class FakeInlet:
    """Scripted chunks, as ``pull_chunk`` returns them, and a time correction."""

    def __init__(self, chunks):
        self.chunks = list(chunks)

    def pull_chunk(self, timeout=0.0, max_samples=1024):
        return self.chunks.pop(0) if self.chunks else ([], [])

    def time_correction(self, timeout=2.0):
        return 0.0


class FakeInfo:
    def nominal_srate(self):
        return 100.0

    def hostname(self):
        return "elsewhere"


class Streams(unittest.TestCase):
    def test_a_silent_stream_is_reported_once_and_again_when_it_resumes(self):
        # Nothing before the first sample is silence; after it, one line each way.
        inlet = FakeInlet([([], []), ([[1.0]], [0.0]), ([], []), ([], []), ([[2.0]], [0.01])])
        stream = _Input(Stream(inlet, FakeInfo(), 0.0), "markers")
        stream.silent_after_s = 0.0
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            for _ in range(5):
                stream.pull()
        lines = err.getvalue().splitlines()
        self.assertEqual(len(lines), 2, lines)
        self.assertIn("no samples", lines[0])
        self.assertIn("samples again", lines[1])

    def test_a_reopened_source_skips_what_the_old_inlet_delivered(self):
        # The new inlet's first chunk overlaps the old one's last sample: sent once.
        old = _Input(Stream(FakeInlet([([[1.0], [2.0]], [0.0, 0.01])]), FakeInfo(), 0.0), "forces")
        old.numbering.next(0)
        old.numbering.next(10_000_000)
        new = _Input(Stream(FakeInlet([([[2.0], [3.0]], [0.01, 0.02])]), FakeInfo(), 0.0, old.tally), "forces")
        samples, t_ns = new.pull()
        self.assertEqual((samples, t_ns), ([[3.0]], [20_000_000]))
        self.assertEqual(new.tally.overlap, 1)

    def test_a_description_listing_another_channel_count_is_refused(self):
        info = pylsl.StreamInfo("mocap", "Mocap", 3, 100.0, pylsl.cf_float32, "count-test")
        chans = info.desc().append_child("channels")
        for label in ("A_X", "A_Y", "A_Z", "B_X"):
            chans.append_child("channel").append_child_value("label", label)
        with self.assertRaisesRegex(ChannelError, "lists 4 channels but the stream carries 3"):
            channels_of(info)
        bare = pylsl.StreamInfo("mocap", "Mocap", 3, 100.0, pylsl.cf_float32, "count-test")
        self.assertEqual([c.label for c in channels_of(bare)], ["", "", ""])

    def test_a_bad_plate_sample_is_flagged_and_plate_forces_turned_onto_the_body(self):
        f = ForceInput.__new__(ForceInput)
        f.up, f.force_on, f.origins, f.surface_z_m = "z", "plate", {}, 0.0
        chans = [Channel(label=f"F{a}1", unit="N") for a in "xyz"]
        chans += [Channel(label=f"COP{a}1", unit="m") for a in "xy"]
        chans.append(Channel(label="Tz1", unit="N*m"))
        (p,) = parse_forces(chans)
        force, cop, tz, flags = f.reading(p, [10.0, 0.0, -700.0, 0.2, 0.3, 1.0])
        self.assertEqual((force, cop, tz, flags), ((-10.0, -0.0, 700.0), (0.2, 0.3, 0.0), -1.0, 0))
        *_, flags = f.reading(p, [10.0, NAN, -700.0, 0.2, 0.3, 1.0])
        self.assertEqual(flags, wire.PLATE_INVALID)



class Emg(unittest.TestCase):
    CHANNELS = [Channel(label=l, unit="microvolts") for l in ("VL", "BF", "GM")]

    def test_channels_are_picked_by_label_in_the_order_asked(self):
        e = parse_emg(self.CHANNELS, 1, ["BF", "GM"], wire.MAX_EMG_CHANNELS)
        self.assertEqual((e.index, e.labels), ([1, 2], ["BF", "GM"]))
        self.assertEqual(e.values([1.0, 2.0, 3.0]), [2.0, 3.0])
        every = parse_emg(self.CHANNELS, 2, None, wire.MAX_EMG_CHANNELS)
        self.assertEqual(every.labels, ["VL", "BF", "GM"])

    def test_an_unknown_label_a_string_stream_and_too_many_channels_are_refused(self):
        with self.assertRaisesRegex(ChannelError, "no channel labelled 'RF'; it has: VL, BF, GM"):
            parse_emg(self.CHANNELS, 1, ["RF"], wire.MAX_EMG_CHANNELS)
        with self.assertRaisesRegex(ChannelError, "float32 or double64"):
            parse_emg(self.CHANNELS, 3, None, wire.MAX_EMG_CHANNELS)
        with self.assertRaisesRegex(ChannelError, "at most 2: pass --emg-channels"):
            parse_emg(self.CHANNELS, 1, None, 2)

    def test_chunks_become_frames_cut_where_samples_are_missing(self):
        e = EmgInput.__new__(EmgInput)
        sent = []

        class Port:
            def send(self, frame):
                sent.append(frame.copy())

        # A 1 kHz stream: one chunk of 20 samples, then one whose first sample is 3 late.
        stamps = [k * 1e-3 for k in range(20)] + [k * 1e-3 for k in range(23, 26)]
        samples = [[float(k), -float(k)] for k in range(len(stamps))]
        info = FakeInfo()
        info.nominal_srate = lambda: 1000.0
        inlet = FakeInlet([(samples[:20], stamps[:20]), (samples[20:], stamps[20:])])
        _Input.__init__(e, Stream(inlet, info, 0.0), "emg")
        e.channels = parse_emg([Channel(label="a"), Channel(label="b")], 1, None, 16)
        e.labels = e.channels.labels
        e.port, e.frame, e.frames = Port(), None, 0
        self.assertEqual(e.poll() + e.poll(), 23)
        self.assertEqual([(f.seq, f.sample_count) for f in sent], [(0, 16), (16, 4), (23, 3)])
        self.assertEqual({f.channels_id for f in sent}, {wire.emg_channels_id(["a", "b"])})
        self.assertEqual(list(sent[1].signal_v[0])[:2], [16.0, -16.0])
        self.assertEqual(sent[2].t_ns[0] - sent[1].t_ns[3], 4_000_000)


if __name__ == "__main__":
    unittest.main()
