"""
Every use of the mcap library's private API in arm_ftc, so that a change in mcap breaks one module.

mcap is pinned in requirements.txt; test/test_bag.py compares the bytes BagWriter writes through
it with Writer.add_message's. BagWriter adds its messages to the chunk that mcap's Writer has
open, as Writer.add_message does, without add_message's dozen Python calls a message: these give
it the Writer's chunk builder, statistics and chunk size, and finish a chunk as the Writer does.
"""


def chunk_state(writer):
    """Return (statistics, chunk builder, chunk size) of the mcap Writer `writer`."""
    return writer._Writer__statistics, writer._Writer__chunk_builder, writer._Writer__chunk_size


def chunk_buffer(chunk):
    """Return the stream the chunk builder `chunk` writes its records into (a BytesIO)."""
    return chunk.record_writer._buffer


def finish_chunk(writer):
    """Write the open chunk of `writer` and its message indexes, as the Writer does when full."""
    writer._Writer__finalize_chunk()
