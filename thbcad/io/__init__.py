"""Readers and writers: G+Smo XML and thbcad's own lossless JSON format."""
