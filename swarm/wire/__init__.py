"""The wire: the topic table, the codec, what receivers check, and junk for fault tests."""
