"""Decoding the protobuf messages of a log's foxglove.* channels with the schema the log itself
carries (google.protobuf through mcap-protobuf-support: a decoder the project did not write)."""

from __future__ import annotations

from typing import Any

from mcap.records import Schema

from controller_runtime.log.reader import LogStream, Other


class ProtobufDecoder:
    """Messages of a stream's protobuf channels as protobuf message objects."""

    def __init__(self, stream: LogStream) -> None:
        from mcap_protobuf.decoder import DecoderFactory

        self.stream = stream
        self.factory = DecoderFactory()
        self._decoders: dict[str, Any] = {}

    def decode(self, item: Other) -> Any:
        decoder = self._decoders.get(item.topic)
        if decoder is None:
            name, encoding, data, message_encoding = self.stream.topics[item.topic]
            decoder = self.factory.decoder_for(message_encoding, Schema(id=0, name=name, encoding=encoding, data=data))
            if decoder is None:
                raise ValueError(f"{item.topic} is not a protobuf channel")
            self._decoders[item.topic] = decoder
        return decoder(item.data)
