"""
The `recover` executable: turn a killed bag into a complete MCAP file.

    recover bags/20261215T080000_F100_MO33.5_TD3.7.mcap        (in place)
    recover killed.mcap -o complete.mcap

A bag whose writer was killed has every message of its closed chunks but no summary
section (index, statistics), so rosbag2-style readers refuse it ("end magic invalid").
``recover`` reads it record by record (``mcap_scan``), keeps every complete message with
its channel, schema and metadata, and writes them again with a summary; a
``jaw_recovery`` metadata record says what the cut lost.  The new file is written beside
the target and renamed over it, so an interrupted recovery leaves the original as it was.
Exit codes: 0 recovered (or already complete), 2 a file that is not a bag or is damaged.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import warnings

from .mcap_scan import BagError, TruncatedBagWarning, scan
from .mcap_writer import McapBagWriter, RecordingError


@dataclasses.dataclass(frozen=True)
class Recovery:
    """What ``recover`` did: the file written, its messages, and what the cut had lost."""

    path: str
    messages: int
    lost: str            # '' when the bag was complete
    rewritten: bool


def recover(path, out=None) -> Recovery:
    """Rewrite the killed bag ``path`` as a complete MCAP at ``out`` (default: in place)."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', TruncatedBagWarning)
        sc = scan(path)
    out = str(path if out is None else out)
    if not sc.truncated and out == str(path):
        return Recovery(out, len(sc.messages), '', False)
    tmp = out + '.recovering'
    w = McapBagWriter(tmp, overwrite=True, chunk_span_ns=None, library='recover')
    try:
        for name, record in sc.metadata.items():
            w.add_metadata(name, record)
        if sc.truncated:
            w.add_metadata('jaw_recovery', {'source_bytes': os.path.getsize(path),
                                            'lost': sc.lost})
        for topic, ch in sc.channels.items():
            w.add_topic(topic, ch.type, schema=(ch.schema_encoding, ch.schema_data),
                        metadata=ch.metadata)
        for m in sc.messages:
            w.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    finally:
        w.close()
    os.replace(tmp, out)
    return Recovery(out, len(sc.messages), sc.lost, True)


def main(args=None) -> int:
    p = argparse.ArgumentParser(prog='recover', description=__doc__.split('\n\n')[0])
    p.add_argument('bag', help='the killed MCAP bag')
    p.add_argument('-o', '--output', help='write the complete bag here (default: in place)')
    opts = p.parse_args(args)
    try:
        r = recover(opts.bag, opts.output)
    except (BagError, RecordingError) as error:
        print(f'recover: {error}', file=sys.stderr)
        return 2
    if not r.rewritten:
        print(f'{r.path}: already complete ({r.messages} messages); nothing to do')
    elif r.lost:
        print(f'{r.path}: recovered {r.messages} messages; lost in the cut: {r.lost}')
    else:
        print(f'{r.path}: copied {r.messages} messages')
    return 0


if __name__ == '__main__':
    sys.exit(main())
