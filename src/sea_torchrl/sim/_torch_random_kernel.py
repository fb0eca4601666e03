"""torch's CPU Mersenne Twister, reproduced: the words of ``random_(-2**63, 2**63 - 1)``, several times
faster; the kernel twin of ``_uniform_noise._random_words_torch`` (``sim.random_words`` in
:data:`sea_torchrl.twins.TWINS`), opt-in (``mt_kernel``, off by default).

The boundary bleed of :mod:`sea_torchrl.sim.segmentation` draws one random byte per pixel, as int64 words.
torch's CPU ``random_`` fills a tensor with a serial per-element loop that calls the generator's MT19937
engine twice per word. The generator's whole state is readable and writable (``torch.Generator.get_state``
/ ``set_state``), so :func:`int64_words` runs the same MT19937 in a compiled loop that twists a 624-word
block, then tempers the block straight into its place in the output (no branch per number): the same
words, and the generator left in the same state, as torch's call (``docs/rendering.md`` has the timings).

The state's byte layout is torch-internal (``CPUGeneratorImplState`` in ATen, little-endian):

=========  ============================================================================
bytes      content
=========  ============================================================================
0:8        uint64 initial seed
8:12       int32 ``left``: the engine twists when a decrement brings it to 0
12:16      int32 ``seeded``
16:24      uint64 ``next``: index of the next state word to temper
24:5016    624 uint64, the MT19937 state words (each < 2**32)
5016:5056  the normal-sample caches (kept as they are)
=========  ============================================================================

Since a torch release could change it, :func:`available` checks once per process that this kernel
reproduces torch on probe generators before :func:`~sea_torchrl.sim.segmentation.random_words` relies on
it; if not, ``random_words`` uses torch's call (with one warning).
"""

from __future__ import annotations

import warnings

import numba
import numpy as np
import torch

#: Size in bytes of a CPU generator's state with the layout above (torch 2.x).
STATE_BYTES = 5056
_N, _M = 624, 397  # MT19937 state words; the offset of the word each twist mixes in
_LEFT_AT, _NEXT_AT, _WORDS_AT = 8, 16, 24  # byte offsets of left, next and the state words


@numba.njit(cache=True, nogil=True)
def _twist(mt):  # pragma: no cover - compiled; tested through int64_words against torch's random_
    """MT19937's ``next_state`` on ``mt`` (624,) uint32, in place and in torch's order (the words after
    the first 227 mix in words this same pass already replaced)."""
    upper, lower, matrix = np.uint32(0x80000000), np.uint32(0x7FFFFFFF), np.uint32(0x9908B0DF)
    one, zero = np.uint32(1), np.uint32(0)
    for i in range(_N - _M):
        y = (mt[i] & upper) | (mt[i + 1] & lower)
        mt[i] = mt[i + _M] ^ (y >> one) ^ ((zero - (y & one)) & matrix)
    for i in range(_N - _M, _N - 1):
        y = (mt[i] & upper) | (mt[i + 1] & lower)
        mt[i] = mt[i + _M - _N] ^ (y >> one) ^ ((zero - (y & one)) & matrix)
    y = (mt[_N - 1] & upper) | (mt[0] & lower)
    mt[_N - 1] = mt[_M - 1] ^ (y >> one) ^ ((zero - (y & one)) & matrix)


@numba.njit(cache=True, nogil=True, inline="always")
def _temper(y):  # pragma: no cover - compiled; tested through int64_words against torch's random_
    """MT19937's output function of one uint32 state word (the casts keep numba's integer promotion from
    widening the arithmetic to 64 bits)."""
    y = np.uint32(y ^ (y >> np.uint32(11)))
    y = np.uint32(y ^ ((y << np.uint32(7)) & np.uint32(0x9D2C5680)))
    y = np.uint32(y ^ ((y << np.uint32(15)) & np.uint32(0xEFC60000)))
    return np.uint32(y ^ (y >> np.uint32(18)))


@numba.njit(cache=True, nogil=True, inline="always")
def word(first, second):  # pragma: no cover - compiled; tested directly and against torch's random_
    """The uint64 bits of the int64 word torch's ``random_(-2**63, 2**63 - 1)`` makes of two engine
    outputs (uint32, in the order drawn).

    torch draws ``r = (first << 32) | second`` and, the range being ``2**64 - 1``, returns
    ``-2**63 + (r % (2**64 - 1))``: ``r`` with its top bit flipped, except ``r = 2**64 - 1``, which wraps
    to ``-2**63``: after the flip it reads ``2**63 - 1``, one below ``-2**63`` modulo ``2**64``, so
    adding the comparison mends it without a branch.
    """
    w = ((np.uint64(first) << np.uint64(32)) | np.uint64(second)) ^ np.uint64(0x8000000000000000)
    return w + np.uint64(w == np.uint64(0x7FFFFFFFFFFFFFFF))


@numba.njit(cache=True, nogil=True, inline="always")
def word_of_pair(pair):  # pragma: no cover - compiled; tested directly and against torch's random_
    """``word(first, second)`` of two adjacent state words read as one uint64 ``pair = first | second <<
    32`` (little-endian memory), both tempered at once in the two 32-bit halves: the masks clear the bits
    a 64-bit shift carries across the halves."""
    v = pair ^ ((pair >> np.uint64(11)) & np.uint64(0x001FFFFF001FFFFF))
    v ^= (v << np.uint64(7)) & np.uint64(0x9D2C56809D2C5680)
    v ^= (v << np.uint64(15)) & np.uint64(0xEFC60000EFC60000)
    v ^= (v >> np.uint64(18)) & np.uint64(0x00003FFF00003FFF)
    w = ((v << np.uint64(32)) | (v >> np.uint64(32))) ^ np.uint64(0x8000000000000000)  # halves swapped
    return w + np.uint64(w == np.uint64(0x7FFFFFFFFFFFFFFF))


@numba.njit(cache=True, nogil=True)
def fill_words(state, out):  # pragma: no cover - compiled; tested through int64_words
    """Draw ``out.size`` int64 words of ``random_(-2**63, 2**63 - 1)`` into ``out``, advancing the engine.

    Args:
        state: (5056,) uint8 a CPU generator's ``get_state()`` bytes (layout in the module docstring),
            edited in place to the state after the draws.
        out: (count,) uint64, the int64 output buffer seen unsigned, written.

    Returns:
        False, with nothing drawn or edited, if ``state`` is not a state this engine reaches (wrong size,
        or counters off torch's invariant below), else True.

    torch's engine, per output: ``if (--left == 0) twist();`` then tempers ``state[next++]``; seeding
    sets ``left = 1, next = 0`` and a twist ``left = 624, next = 0``, so ``next + left == 625`` after
    every output. ``left - 1`` outputs remain in the current block, and a twist happens only when one
    more is needed (a call that ends on a block's last word leaves ``left = 1``, as torch does).

    The 624 words sit in a buffer at offset ``o`` (0 or 1) chosen so that each word's two outputs are
    one aligned uint64 of it, tempered by :func:`word_of_pair` with no branch; that holds in every block
    (the first one starts at ``next``, the others at 0 after a word straddling the twist, each an even
    number of outputs from the first when ``o = next & 1``). Only a word whose two outputs straddle a
    twist is assembled on its own.
    """
    if state.size != STATE_BYTES:
        return False
    left_field = state[_LEFT_AT : _LEFT_AT + 4].view(np.int32)
    next_field = state[_NEXT_AT : _NEXT_AT + 8].view(np.uint64)
    words = state[_WORDS_AT : _WORDS_AT + 8 * _N].view(np.uint64)
    left = np.int64(left_field[0])
    if next_field[0] > np.uint64(_N):
        return False
    next_ = np.int64(next_field[0])
    if not ((left == 1 and next_ == 0) or (1 <= left <= _N and next_ + left == _N + 1)):
        return False
    o = next_ & 1
    buf = np.empty(_N + 2, dtype=np.uint32)
    mt = buf[o : o + _N]
    pairs64 = buf.view(np.uint64)
    for i in range(_N):
        mt[i] = np.uint32(words[i])
    total = 2 * out.size  # engine outputs
    avail = left - 1  # outputs torch takes from this block before its decrement of left reaches 0
    j = 0  # outputs drawn so far; word k takes outputs 2k (its high half) and 2k + 1
    first = np.uint32(0)  # the high half of a word whose low half lies past a twist
    while j < total:
        if avail == 0:
            _twist(mt)
            # torch sets left = 624 after the decrement that triggered the twist: 625 before it.
            left, next_, avail = _N + 1, 0, _N
        take = min(avail, total - j)
        q = 0  # outputs of this block slice used so far
        if j & 1:  # the slice begins with the low half of a word begun before the twist
            out[j >> 1] = word(first, _temper(mt[next_]))
            q = 1
        pairs = (take - q) >> 1
        k, at = (j + q) >> 1, (o + next_ + q) >> 1  # o + next_ + q is even by the choice of o
        src, dst = pairs64[at : at + pairs], out[k : k + pairs]
        for p in range(pairs):  # the hot loop, vectorised by LLVM
            dst[p] = word_of_pair(src[p])
        if (take - q) & 1:  # the slice ends with a high half: its low half comes after the next twist
            first = _temper(mt[next_ + take - 1])
        j += take
        next_ += take
        left -= take
        avail -= take
    for i in range(_N):
        words[i] = np.uint64(mt[i])
    left_field[0] = np.int32(left)
    next_field[0] = np.uint64(next_)
    return True


def int64_words(count: int, generator: torch.Generator) -> torch.Tensor | None:
    """(count,) int64 ``torch.empty(count, dtype=torch.int64).random_(-2**63, 2**63 - 1,
    generator=generator)`` for a CPU ``generator``, leaving it in the state torch's call leaves.

    Returns None (nothing drawn) for a generator on another device or a state without the expected
    layout (:func:`fill_words`). Unlike torch's call, not guarded against another thread drawing from
    ``generator`` meanwhile.

    Examples:
        >>> a, b = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
        >>> words = int64_words(1000, a)
        >>> torch.equal(words, torch.empty(1000, dtype=torch.int64).random_(-2**63, 2**63 - 1, generator=b))
        True
        >>> torch.equal(a.get_state(), b.get_state())
        True
    """
    if generator.device.type != "cpu":  # another engine, another state layout
        return None
    out = torch.empty(count, dtype=torch.int64)
    if count == 0:  # torch draws nothing either
        return out
    state = generator.get_state()  # a copy: edited, then written back
    if not fill_words(state.numpy(), out.numpy().view(np.uint64)):
        return None
    generator.set_state(state)
    return out


#: (seed, engine outputs drawn before, words) of the probes :func:`available` compares with torch: fresh
#: generators (``left = 1, next = 0``), ``left`` at 624 (1 or 625 before: a block just begun), at 1 (624
#: before: the next output twists), at odd and even places mid-block, counts ending on and across block
#: boundaries (312 words = one block).
_PROBES: tuple[tuple[int, int, int], ...] = (
    (0, 0, 1), (1, 0, 312), (2, 0, 313), (3, 1, 5), (4, 624, 1), (5, 624, 312), (6, 625, 1000),
    (7, 311, 1249), (8, 312, 624), (9, 1247, 625), (2**40 + 9, 17, 3001),
)
_available: bool | None = None


def _reproduces_torch() -> bool:
    """Whether :func:`int64_words` gives torch's words and states on the probes (and the state size is
    the one the layout describes)."""
    if generator_state_bytes() != STATE_BYTES:
        return False
    for seed, before, count in _PROBES:
        ours, ref = torch.Generator().manual_seed(seed), torch.Generator().manual_seed(seed)
        for gen in (ours, ref):  # one engine output per int32
            torch.empty(before, dtype=torch.int32).random_(generator=gen)
        words = int64_words(count, ours)
        expected = torch.empty(count, dtype=torch.int64).random_(-(2**63), 2**63 - 1, generator=ref)
        if words is None or not torch.equal(words, expected):
            return False
        if not torch.equal(ours.get_state(), ref.get_state()):
            return False
    return True


def generator_state_bytes() -> int:
    """Size in bytes of a CPU ``torch.Generator``'s state in this torch."""
    return torch.Generator().get_state().numel()


def available() -> bool:
    """Whether :func:`int64_words` reproduces this torch's CPU generator: checked on the first call of the
    process (compiling the kernel), then cached. False, with one warning, if it does not."""
    global _available
    if _available is None:
        try:
            _available = _reproduces_torch()
        except Exception as error:  # noqa: BLE001 - any failure means: use torch's own call
            warnings.warn(f"torch_random_kernel: self-check raised {error!r}", RuntimeWarning, stacklevel=2)
            _available = False
        else:
            if not _available:
                warnings.warn("torch_random_kernel does not reproduce this torch's CPU generator "
                              f"(torch {torch.__version__}); random_words uses torch's random_",
                              RuntimeWarning, stacklevel=2)
    return _available


__all__ = ["available", "int64_words", "fill_words", "word", "generator_state_bytes", "STATE_BYTES"]
