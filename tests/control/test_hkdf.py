"""HKDF-SHA256 against RFC 5869's own test vectors (``control.ipc.hkdf``)."""

from __future__ import annotations

import pytest

from haptwin.control.ipc.hkdf import expand, extract, hkdf
from haptwin.errors import ConfigError

IKM = bytes([0x0B] * 22)


def test_rfc_5869_test_case_1():
    salt = bytes.fromhex("000102030405060708090a0b0c")
    info = bytes.fromhex("f0f1f2f3f4f5f6f7f8f9")
    prk = extract(salt, IKM)
    assert prk.hex() == "077709362c2e32df0ddc3f0dc47bba6390b6c73bb50f9c3122ec844ad7c2b3e5"
    okm = hkdf(IKM, salt, info, 42)  # two blocks of output, the second one cut
    assert okm.hex() == (
        "3cb25f25faacd57a90434f64d0362f2a2d2d0a90cf1a5a4c5db02d56ecc4c5bf34007208d5b887185865"
    )
    assert expand(prk, info, 42) == okm


def test_rfc_5869_test_case_3_an_empty_salt_is_hash_length_zeros():
    prk = extract(b"", IKM)
    assert prk.hex() == "19ef24a32c717b167f33a91d6f648bdf96596776afdb6377ac434c1c293ccb04"
    assert hkdf(IKM, b"", b"", 42).hex() == (
        "8da4e775a563c18f715f802a063c5a31b8a11f5c5ee1879ec3454e5f3c738d2d9d201395faa4b61a96c8"
    )
    assert extract(bytes(32), IKM) == prk


@pytest.mark.parametrize("length", [0, 255 * 32 + 1])
def test_an_output_length_outside_the_rfcs_bound_is_refused(length):
    with pytest.raises(ConfigError, match="hkdf.length"):
        expand(bytes(32), b"", length)
