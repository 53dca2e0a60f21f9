"""
Bad bags: empty, foreign, corrupt, truncated, without a needed topic.

Each gives one error that names the file and what is wrong, except a truncated bag, which
still gives every complete message with a warning that says what was lost.  The `replay`
executable turns the errors into one line on stderr and exit code 2.
"""

import pathlib
import subprocess
import warnings

import pytest

from jaw_sim_pkg.analysis import bags, trials
from jaw_sim_pkg.nodes import replay_node
from jaw_sim_pkg.rig.config import RigConfig
from jaw_sim_pkg.rig.lockstep import run_offline
from jaw_sim_pkg.tools import offline_bag

CHUNK = 16 * 1024          # small chunks, so that a cut can fall between them


def _write(path, topics=offline_bag.MEASUREMENT_TOPICS, chunk_size=CHUNK):
    cfg = RigConfig.from_values({'initial_force': 60, 'mouth_opening': 27.5,
                                 'travel_distance': 2.4, 'noise': True, 'auto_trigger': True,
                                 'realtime': False, 'ramp_rate': 5000, 'seed': 3,
                                 'display_rate_hz': 10000, 'topics': list(topics)})
    offline_bag.write(str(path), _run(cfg), cfg, chunk_size=chunk_size)
    return path


_RUNS = {}


def _run(cfg):
    key = (cfg.seed, cfg.ramp_rate_n_s)
    if key not in _RUNS:
        _RUNS[key] = run_offline(cfg)
    return _RUNS[key]


@pytest.fixture(scope='module')
def good(tmp_path_factory):
    return _write(tmp_path_factory.mktemp('bags') / 'good.mcap')


def _chunk_indexes(path):
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        return make_reader(f).get_summary().chunk_indexes


def _chunks(path):
    """(start, end) byte offsets of every chunk record, from the bag's own summary."""
    return sorted((ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length)
                  for ci in _chunk_indexes(path))


def _cut(src, dst, size):
    dst.write_bytes(pathlib.Path(src).read_bytes()[:size])
    return dst


def test_good_bag_reads_without_warning(good):
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        sc = bags.scan(good)
    assert not sc.truncated
    assert len(_chunks(good)) >= 4
    assert set(sc.channels) == set(offline_bag.MEASUREMENT_TOPICS)
    assert sc.counts()[bags.TOPIC_FORCE] == sc.counts()[bags.TOPIC_POSITION] > 100


def test_empty_file(tmp_path):
    p = tmp_path / 'empty.mcap'
    p.write_bytes(b'')
    with pytest.raises(bags.BagError, match=r'empty\.mcap: empty file \(0 bytes\)'):
        bags.scan(p)
    with pytest.raises(bags.BagError, match='empty.mcap'):
        trials.load(p)


def test_foreign_file(tmp_path):
    p = tmp_path / 'notes.mcap'
    p.write_text('a text file, not a bag\n' * 10)
    with pytest.raises(bags.BagError, match=r'notes\.mcap: not an MCAP file'):
        bags.read_trials(p)


def test_recording_without_messages(tmp_path):
    from jaw_sim_pkg.nodes.mcap_bag import McapBagWriter
    p = tmp_path / 'nothing.mcap'
    w = McapBagWriter(str(p))
    w.add_topic(bags.TOPIC_FORCE, 'jaw_interfaces/msg/StrainGaugeForce')
    w.close()
    with pytest.raises(bags.BagError, match=r'nothing\.mcap: the bag holds no messages'):
        trials.load(p)


def test_corrupt_chunk(good, tmp_path):
    data = bytearray(good.read_bytes())
    start, end = _chunks(good)[1]
    mid = (start + end) // 2
    data[mid:mid + 16] = bytes(16)       # a disk error inside the compressed messages
    p = tmp_path / 'corrupt.mcap'
    p.write_bytes(bytes(data))
    with pytest.raises(bags.BagError, match=r'corrupt\.mcap: corrupt bag: a chunk of messages '
                                            r'from t = [0-9.]+ s does not unpack'):
        bags.scan(p)


def test_corrupt_record_length_in_a_finished_file(good, tmp_path):
    data = bytearray(good.read_bytes())
    start, _ = _chunks(good)[2]
    data[start + 1:start + 9] = (10 ** 9).to_bytes(8, 'little')
    p = tmp_path / 'length.mcap'
    p.write_bytes(bytes(data))
    # a finished file (footer at its end) that a record claims to run past: damage, not a cut
    with pytest.raises(bags.BagError, match=r'length\.mcap: corrupt bag: Chunk record at byte'):
        bags.scan(p)


def test_truncated_inside_a_chunk_keeps_every_complete_message(good, tmp_path):
    full = bags.scan(good)
    chunks = _chunks(good)
    start, end = chunks[2]
    p = _cut(good, tmp_path / 'killed.mcap', (start + end) // 2)
    with pytest.warns(bags.TruncatedBagWarning) as record:
        sc = bags.scan(p)
    text = str(record[0].message)
    assert 'killed.mcap' in text and 'truncated' in text
    assert 'lost: the chunk of messages from t = ' in text and 'bytes written' in text
    assert sc.truncated
    # exactly the messages of the two complete chunks, as recorded
    assert 0 < len(sc.messages) < len(full.messages)
    assert sc.messages == full.messages[:len(sc.messages)]
    # they end where the second chunk ends; the warning names the first lost instant
    indexes = sorted(_chunk_indexes(good), key=lambda ci: ci.chunk_start_offset)
    assert max(m.log_time_ns for m in sc.messages) == max(
        ci.message_end_time for ci in indexes[:2])
    assert f't = {indexes[2].message_start_time * 1e-9:.4f} s' in text


def test_truncated_after_the_data_loses_nothing(good, tmp_path):
    full = bags.scan(good)
    data = good.read_bytes()
    # cut inside the summary section: every message is there, only the index is lost
    _, end = _chunks(good)[-1]
    p = _cut(good, tmp_path / 'nosummary.mcap', end + (len(data) - end) * 2 // 3)
    with pytest.warns(bags.TruncatedBagWarning, match='no message, only the summary'):
        sc = bags.scan(p)
    assert sc.messages == full.messages


def test_truncated_before_the_first_chunk_is_an_error(good, tmp_path):
    start, end = _chunks(good)[0]
    p = _cut(good, tmp_path / 'early.mcap', (start + end) // 2)
    with pytest.raises(bags.BagError, match=r'early\.mcap: truncated bag .* no complete '
                                            r'message: the chunk of messages'):
        bags.scan(p)


def test_truncated_bag_still_gives_its_trial(good, tmp_path):
    chunks = _chunks(good)
    start, end = chunks[-1]
    p = _cut(good, tmp_path / 'cut.mcap', (start + end) // 2)
    with pytest.warns(bags.TruncatedBagWarning):
        got = trials.load(p)
    assert len(got) == 1
    tr = got[0]
    assert tr.truncated and not tr.complete        # TRIAL_DONE was in the lost chunk
    assert tr.t_s[0] < 0 < tr.t_s[-1]


def test_missing_topic(tmp_path):
    # a bag of per-sample topics only (as before the sensor blocks), without the position
    p = _write(tmp_path / 'noposition.mcap',
               topics=[t for t in offline_bag.MEASUREMENT_TOPICS
                       if t not in (bags.TOPIC_POSITION, bags.TOPIC_SENSOR_BLOCK)])
    with pytest.raises(bags.BagError, match=r'noposition\.mcap: missing topic\(s\) '
                                            r'/sensors/lower_bar_position; a trial needs'):
        trials.load(p)
    with pytest.raises(bags.BagError, match='noposition.mcap: missing topic'):
        bags.read_trials(p)


def test_folder_without_bags(tmp_path):
    with pytest.raises(bags.BagError, match='folder holds no .mcap bag'):
        trials.load(tmp_path)
    with pytest.raises(bags.BagError, match='no such bag or folder'):
        trials.load(tmp_path / 'missing')


@pytest.mark.parametrize('kind', ['empty', 'foreign', 'corrupt', 'early', 'missing'])
def test_replay_gives_one_line_and_exit_2(kind, good, tmp_path, capsys):
    p = tmp_path / f'{kind}.mcap'
    if kind == 'empty':
        p.write_bytes(b'')
    elif kind == 'foreign':
        p.write_text('hello')
    elif kind == 'corrupt':
        data = bytearray(good.read_bytes())
        start, end = _chunks(good)[0]
        data[(start + end) // 2] ^= 0xFF
        p.write_bytes(bytes(data))
    elif kind == 'early':
        _cut(good, p, 200)
    assert replay_node.main([str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert err.startswith(f'replay: {p}')


def test_replay_executable_on_a_corrupt_bag(good, tmp_path):
    data = bytearray(good.read_bytes())
    start, end = _chunks(good)[1]
    data[(start + end) // 2] ^= 0xFF
    p = tmp_path / 'bad.mcap'
    p.write_bytes(bytes(data))
    r = subprocess.run(['replay', str(p)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().count('\n') == 0 and 'Traceback' not in r.stderr
    assert 'bad.mcap: corrupt bag' in r.stderr


# --- summary: one line for every bad file; a killed bag with a warning ------------------------
def _json_mcap(path, topic):
    from mcap.writer import Writer
    with open(path, 'wb') as f:
        w = Writer(f)
        w.start(profile='', library='test')
        sid = w.register_schema(name='Foo', encoding='jsonschema', data=b'{}')
        cid = w.register_channel(topic=topic, message_encoding='json', schema_id=sid)
        w.add_message(cid, log_time=1, data=b'{"force_n": 1.0}', publish_time=1)
        w.finish()
    return path


@pytest.mark.parametrize('kind', ['empty', 'random', 'early', 'corrupt', 'json_rig_topic',
                                  'json_other_topic', 'folder'])
def test_summary_gives_one_line_and_exit_2(kind, good, tmp_path, capsys):
    from jaw_sim_pkg import summary
    p = tmp_path / f'{kind}.mcap'
    if kind == 'empty':
        p.write_bytes(b'')
    elif kind == 'random':
        p.write_bytes(bytes(range(256)) * 40)
    elif kind == 'early':
        _cut(good, p, 200)
    elif kind == 'corrupt':
        data = bytearray(good.read_bytes())
        start, end = _chunks(good)[0]
        data[(start + end) // 2] ^= 0xFF
        p.write_bytes(bytes(data))
    elif kind == 'json_rig_topic':
        _json_mcap(p, '/sensors/strain_gauge')
    elif kind == 'json_other_topic':
        _json_mcap(p, '/camera/info')
    else:
        p = tmp_path
    assert summary.main([str(p)]) == 2
    out, err = capsys.readouterr()
    assert err.count('\n') == 1 and 'Traceback' not in err, err
    assert err.startswith(f'summary: {p}') and out == ''


def test_summary_reads_a_killed_bag_with_a_warning(good, tmp_path, capsys):
    from jaw_sim_pkg import summary
    start, end = _chunks(good)[-1]
    p = _cut(good, tmp_path / 'killed.mcap', (start + end) // 2)
    assert summary.main([str(p)]) == 0
    out, err = capsys.readouterr()
    assert err.count('\n') == 1 and err.startswith('summary: warning:') and 'truncated' in err
    assert 'truncated (recorder killed)' in out and 'recover' in out


def test_summary_into_a_closed_pipe_says_nothing(good):
    r = subprocess.run(f'summary {good} | head -1', shell=True, capture_output=True, text=True,
                       timeout=60)
    assert r.stdout.startswith('bag: ') and r.stderr == ''


def test_replay_refuses_a_json_mcap_naming_the_encoding(tmp_path, capsys):
    p = _json_mcap(tmp_path / 'json.mcap', '/sensors/strain_gauge')
    assert replay_node.main([str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and "'json' messages" in err


def test_folder_of_two_parameter_sets_is_refused(good, tmp_path):
    from jaw_sim_pkg.model.parameters import INDEX, defaults
    cfg = RigConfig.from_values({'initial_force': 60, 'mouth_opening': 27.5,
                                 'travel_distance': 2.4, 'auto_trigger': True,
                                 'realtime': False, 'ramp_rate': 5000, 'noise': True,
                                 'seed': 3, 'topics': list(offline_bag.MEASUREMENT_TOPICS)})
    p = defaults().copy()
    p[INDEX['opener_force']] *= 1.1
    (tmp_path / 'a.mcap').write_bytes(good.read_bytes())
    offline_bag.write(str(tmp_path / 'b.mcap'), run_offline(cfg, params=p), cfg, p)
    with pytest.raises(bags.BagError, match='the bags mix parameter sets: .*a.mcap has '
                                            'parameter hash'):
        bags.read_trials(tmp_path)
    r = subprocess.run(['diagnose', str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and 'mix parameter sets' in r.stderr
    assert r.stderr.strip().count('\n') == 0
