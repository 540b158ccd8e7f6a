//! NMEA 0183 framing of AIS (IEC 61162-1, ITU-R M.1371 Annex 8): the optional tag block,
//! the checksum, the `!xxVDM`/`!xxVDO` fields and the reassembly of multi-sentence
//! messages. The bits themselves are decoded by `nmea-parser` (see [`crate::decode`]);
//! here is only what it does not check: it accepts a sentence without a checksum, does
//! not bound its fragment store, and reads a payload shorter than its message type as
//! zeros.

/// Why a line was not taken. Each is counted by the decoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, thiserror::Error)]
pub enum Skip {
    #[error("not an AIS sentence")]
    NotAis,
    #[error("no checksum")]
    NoChecksum,
    #[error("bad checksum")]
    BadChecksum,
    #[error("bad tag block")]
    BadTagBlock,
    #[error("malformed fields")]
    Malformed,
    #[error("characters outside AIS's 6-bit armour")]
    BadPayload,
    #[error("a fragment out of order or without its first")]
    FragmentOutOfOrder,
    #[error("an incomplete message dropped (its fragments stopped)")]
    FragmentsLost,
    #[error("shorter than its message type")]
    Truncated,
    #[error("a message type not used for ships")]
    UnknownType,
    #[error("a position out of range")]
    BadPosition,
    #[error("the decoder refused it")]
    Undecodable,
}

/// One whole AIS message: its payload (6-bit armoured) and what came with it.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub payload: String,
    pub fill_bits: u32,
    /// The radio channel, A or B (empty when the sentence gave none).
    pub channel: String,
    /// `!AIVDO`: the receiver's own ship.
    pub own: bool,
    /// The tag block's `c:` time, Unix s, when there was one.
    pub sent_unix_s: Option<f64>,
}

impl Message {
    pub fn bits(&self) -> usize {
        (self.payload.len() * 6).saturating_sub(self.fill_bits as usize)
    }

    /// The message type: the first six bits.
    pub fn message_type(&self) -> u32 {
        self.payload.bytes().next().map_or(0, |c| armour_value(c).unwrap_or(0) as u32)
    }

    /// The message as one sentence, for a decoder that wants sentences.
    pub fn sentence(&self) -> String {
        let talker = if self.own { "AIVDO" } else { "AIVDM" };
        let body = format!("{talker},1,1,,{},{},{}", self.channel, self.payload, self.fill_bits);
        format!("!{body}*{:02X}", checksum(&body))
    }
}

/// The XOR of the bytes between the start character and `*`.
pub fn checksum(body: &str) -> u8 {
    body.bytes().fold(0, |a, b| a ^ b)
}

/// The 6-bit value of an armoured payload character (ITU-R M.1371 Annex 8, Table 44).
pub fn armour_value(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'W' => Some(c - 48),
        b'`'..=b'w' => Some(c - 56),
        _ => None,
    }
}

/// Fragments of messages still being assembled, at most; older ones are dropped.
const MAX_OPEN: usize = 64;
/// The most fragments a message may have (a 5-slot message is 1 to 5 sentences; NMEA
/// allows 9).
const MAX_FRAGMENTS: usize = 9;
/// The longest line taken, bytes (NMEA's limit is 82, tag blocks add some).
pub const MAX_LINE: usize = 512;

/// Parses a tag block (`\c:1700000000,s:rx1*5A\`): its checksum and its `c:` time.
fn tag_block(tag: &str) -> Result<Option<f64>, Skip> {
    let (body, sum) = tag.rsplit_once('*').ok_or(Skip::BadTagBlock)?;
    let given = u8::from_str_radix(sum, 16).map_err(|_| Skip::BadTagBlock)?;
    if sum.len() != 2 || checksum(body) != given {
        return Err(Skip::BadTagBlock);
    }
    let mut time = None;
    for field in body.split(',') {
        if let Some(c) = field.strip_prefix("c:") {
            let v: f64 = c.parse().map_err(|_| Skip::BadTagBlock)?;
            // Some receivers send milliseconds.
            let s = if v > 1e11 { v / 1000.0 } else { v };
            if !(s.is_finite() && s > 0.0) {
                return Err(Skip::BadTagBlock);
            }
            time = Some(s);
        }
    }
    Ok(time)
}

struct Open {
    count: usize,
    next: usize,
    channel: String,
    id: String,
    payload: String,
    fill_bits: u32,
    own: bool,
    sent_unix_s: Option<f64>,
}

/// Turns lines into whole messages. Fragments must come in order, as every receiver
/// sends them; a fragment that does not continue an open message is skipped, and so is
/// the message it broke.
#[derive(Default)]
pub struct Framer {
    open: Vec<Open>,
}

impl std::fmt::Debug for Framer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Framer").field("open", &self.open.len()).finish()
    }
}

impl Framer {
    /// One line of the feed. `Ok(None)`: a fragment, kept for the rest. `Err(FragmentsLost)`
    /// reports an open message that this line's fragment dropped; the caller may call
    /// again with nothing.
    pub fn line(&mut self, line: &str) -> Result<Option<Message>, Skip> {
        let line = line.trim_matches(|c: char| c.is_ascii_whitespace() || c == '\0');
        if line.len() > MAX_LINE || !line.is_ascii() {
            return Err(Skip::NotAis);
        }
        let (sent_unix_s, sentence) = match line.strip_prefix('\\') {
            Some(rest) => {
                let (tag, sentence) = rest.split_once('\\').ok_or(Skip::BadTagBlock)?;
                (tag_block(tag)?, sentence)
            }
            None => (None, line),
        };
        let body = sentence.strip_prefix('!').ok_or(Skip::NotAis)?;
        let (body, sum) = body.rsplit_once('*').ok_or(Skip::NoChecksum)?;
        let talker = body.split(',').next().unwrap_or("");
        if talker.len() != 5 || !(talker.ends_with("VDM") || talker.ends_with("VDO")) {
            return Err(Skip::NotAis);
        }
        let given = (sum.len() == 2).then(|| u8::from_str_radix(sum, 16).ok()).flatten().ok_or(Skip::BadChecksum)?;
        if checksum(body) != given {
            return Err(Skip::BadChecksum);
        }
        let f: Vec<&str> = body.split(',').collect();
        if f.len() != 7 {
            return Err(Skip::Malformed);
        }
        let count: usize = f[1].parse().map_err(|_| Skip::Malformed)?;
        let number: usize = f[2].parse().map_err(|_| Skip::Malformed)?;
        let (id, channel, payload) = (f[3], f[4], f[5]);
        let fill_bits: u32 = f[6].parse().map_err(|_| Skip::Malformed)?;
        if !(1..=MAX_FRAGMENTS).contains(&count) || !(1..=count).contains(&number) || fill_bits > 5 || channel.len() > 1 || id.len() > 1 {
            return Err(Skip::Malformed);
        }
        if payload.is_empty() || payload.bytes().any(|c| armour_value(c).is_none()) {
            return Err(Skip::BadPayload);
        }
        let own = talker.ends_with("VDO");
        if count == 1 {
            return Ok(Some(Message { payload: payload.to_owned(), fill_bits, channel: channel.to_owned(), own, sent_unix_s }));
        }
        let at = self.open.iter().position(|o| o.id == id && o.channel == channel && o.count == count);
        if number == 1 {
            // A first fragment replaces one left open with the same id: that one is lost.
            let lost = at.map(|i| self.open.remove(i)).is_some();
            if self.open.len() >= MAX_OPEN {
                self.open.remove(0);
            }
            let sent = sent_unix_s;
            self.open.push(Open { count, next: 2, channel: channel.to_owned(), id: id.to_owned(), payload: payload.to_owned(), fill_bits, own, sent_unix_s: sent });
            return if lost { Err(Skip::FragmentsLost) } else { Ok(None) };
        }
        let Some(i) = at.filter(|&i| self.open[i].next == number) else {
            if let Some(i) = at {
                self.open.remove(i);
            }
            return Err(Skip::FragmentOutOfOrder);
        };
        let o = &mut self.open[i];
        o.payload.push_str(payload);
        o.fill_bits = fill_bits;
        o.next += 1;
        if number < count {
            return Ok(None);
        }
        let o = self.open.remove(i);
        Ok(Some(Message { payload: o.payload, fill_bits: o.fill_bits, channel: o.channel, own: o.own, sent_unix_s: o.sent_unix_s }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_single_sentence_with_a_tag_block() {
        let mut f = Framer::default();
        let m = f.line("\\s:rx1,c:1700000000*01\\!AIVDM,1,1,,B,15M67FC000G?ufbE`FepT@3n00Sa,0*5C").unwrap().unwrap();
        assert_eq!(m.message_type(), 1);
        assert_eq!(m.bits(), 168);
        assert_eq!(m.sent_unix_s, Some(1_700_000_000.0));
        assert_eq!(m.channel, "B");
        assert_eq!(Framer::default().line(&m.sentence()).unwrap().unwrap().payload, m.payload);
    }

    #[test]
    fn checksums_are_required_and_checked() {
        let mut f = Framer::default();
        assert_eq!(f.line("!AIVDM,1,1,,B,15M67FC000G?ufbE`FepT@3n00Sa,0"), Err(Skip::NoChecksum));
        assert_eq!(f.line("!AIVDM,1,1,,B,15M67FC000G?ufbE`FepT@3n00Sa,0*5D"), Err(Skip::BadChecksum));
        assert_eq!(f.line("$GPGGA,1,2*00"), Err(Skip::NotAis));
        assert_eq!(f.line("\\c:1*00\\!AIVDM,1,1,,B,15M67FC000G?ufbE`FepT@3n00Sa,0*5C"), Err(Skip::BadTagBlock));
    }

    fn sentence(count: usize, number: usize, id: &str, payload: &str, fill: u32) -> String {
        let body = format!("AIVDM,{count},{number},{id},A,{payload},{fill}");
        format!("!{body}*{:02X}", checksum(&body))
    }

    #[test]
    fn fragments_are_joined_in_order_and_refused_out_of_order() {
        let mut f = Framer::default();
        assert_eq!(f.line(&sentence(2, 1, "3", "55P5TL01VIaAL@7WKO@mBplU@<PDhh000000001S;AJ::4A80?4i@E53", 0)), Ok(None));
        let m = f.line(&sentence(2, 2, "3", "1@0000000000000", 2)).unwrap().unwrap();
        assert_eq!(m.message_type(), 5);
        assert_eq!(m.bits(), 424);
        // The second without the first; then the first twice.
        assert_eq!(f.line(&sentence(2, 2, "4", "1@0000000000000", 2)), Err(Skip::FragmentOutOfOrder));
        assert_eq!(f.line(&sentence(2, 1, "5", "55P5", 0)), Ok(None));
        assert_eq!(f.line(&sentence(2, 1, "5", "55P5", 0)), Err(Skip::FragmentsLost));
        assert_eq!(f.line(&sentence(1, 1, "", "5!P5", 0)), Err(Skip::BadPayload));
    }

    #[test]
    fn open_messages_are_bounded() {
        let mut f = Framer::default();
        for i in 0..10_000 {
            let _ = f.line(&sentence(2, 1, &((i % 10).to_string()), "55P5", 0));
            let _ = f.line(&format!("!AIVDM,2,1,{},{},55P5,0*00", i % 10, ["A", "B"][i % 2]));
        }
        assert!(f.open.len() <= MAX_OPEN);
    }
}
