//! docs/protocol.md is the specification an outside implementation is
//! written from: the version it states must be the one frames carry, and
//! a frame must start with it as the document says.

use protocol::{Control, Message, PROTOCOL_VERSION, codec};

fn document() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocol.md");
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"))
}

#[test]
fn the_document_states_the_version_frames_carry() {
    let doc = document();
    let marker = "(currently **";
    let at = doc.find(marker).expect("docs/protocol.md states the current protocol version");
    let rest = &doc[at + marker.len()..];
    let stated: u16 =
        rest[..rest.find("**").expect("the version is in bold")].parse().expect("the version is a number");
    assert_eq!(stated, PROTOCOL_VERSION, "docs/protocol.md says version {stated}, frames carry {PROTOCOL_VERSION}");
    // Bytes 0-1 of a frame: the version, little endian.
    let frame = codec::encode(&Message::Control(Control::Stop));
    assert_eq!(u16::from_le_bytes([frame[0], frame[1]]), stated);
}
