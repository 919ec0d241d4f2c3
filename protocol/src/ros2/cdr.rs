//! The ROS 2 messages p2x speaks, in CDR (little-endian, with the 4-byte
//! encapsulation header `00 01 00 00`; fields aligned to their size from
//! the end of that header), as rmw_zenoh carries them. Decoding treats the
//! bytes as hostile: every length is bounded, a short buffer is an error,
//! and the numbers a bridge acts on must be finite.

use thiserror::Error;

/// The CDR little-endian encapsulation header.
const ENCAPSULATION: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Longest `frame_id` accepted.
pub const MAX_FRAME_ID: usize = 256;
/// Most rays in a scan accepted.
pub const MAX_RAYS: usize = 1 << 16;

/// Why bytes are not the message they should be.
#[derive(Debug, Error, PartialEq)]
pub enum CdrError {
    /// The buffer ended early.
    #[error("the message ends early (at byte {0})")]
    Short(usize),
    /// Not little-endian CDR.
    #[error("not little-endian CDR (encapsulation {0:02x?})")]
    Encapsulation([u8; 4]),
    /// A sequence or string longer than allowed.
    #[error("{what} of {len} is over the limit {max}")]
    TooLong {
        /// Which field.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The bound.
        max: usize,
    },
    /// A string that is not UTF-8 or lacks its terminating NUL.
    #[error("a string is not NUL-terminated UTF-8")]
    BadString,
    /// A number that must be finite is not.
    #[error("{0} is not finite")]
    NotFinite(&'static str),
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

impl Time {
    /// The system clock now.
    pub fn now() -> Self {
        let d = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        Self { sec: i32::try_from(d.as_secs()).unwrap_or(i32::MAX), nanosec: d.subsec_nanos() }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// Time stamp.
    pub stamp: Time,
    /// Frame.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Pose`: position (x, y, z) and orientation (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position (m).
    pub position: [f64; 3],
    /// Orientation quaternion (x, y, z, w).
    pub orientation: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Self { position: [0.0; 3], orientation: [0.0, 0.0, 0.0, 1.0] }
    }
}

/// `nav_msgs/msg/OccupancyGrid` (with its `MapMetaData`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OccupancyGrid {
    /// Header.
    pub header: Header,
    /// When the map was loaded.
    pub map_load_time: Time,
    /// Cell side (m).
    pub resolution: f32,
    /// Cells across.
    pub width: u32,
    /// Cells down.
    pub height: u32,
    /// Pose of cell (0, 0)'s corner.
    pub origin: Pose,
    /// Row-major: −1 unknown, 0 free, 100 occupied.
    pub data: Vec<i8>,
}

/// `sensor_msgs/msg/LaserScan`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LaserScan {
    /// Header.
    pub header: Header,
    /// First ray's angle (rad).
    pub angle_min: f32,
    /// Last ray's angle (rad).
    pub angle_max: f32,
    /// Angle between rays (rad).
    pub angle_increment: f32,
    /// Time between rays (s).
    pub time_increment: f32,
    /// Time between scans (s).
    pub scan_time: f32,
    /// Shortest valid range (m).
    pub range_min: f32,
    /// Longest valid range (m).
    pub range_max: f32,
    /// Range per ray (m).
    pub ranges: Vec<f32>,
    /// Intensity per ray.
    pub intensities: Vec<f32>,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    /// Header.
    pub header: Header,
    /// Pose.
    pub pose: Pose,
}

struct Writer(Vec<u8>);

impl Writer {
    fn new() -> Self {
        Self(ENCAPSULATION.to_vec())
    }
    fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
    fn time(&mut self, t: Time) {
        self.i32(t.sec);
        self.u32(t.nanosec);
    }
    fn header(&mut self, h: &Header) {
        self.time(h.stamp);
        self.string(&h.frame_id);
    }
    fn pose(&mut self, p: &Pose) {
        for v in p.position.iter().chain(&p.orientation) {
            self.f64(*v);
        }
    }
    fn f32s(&mut self, v: &[f32]) {
        self.u32(v.len() as u32);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        let head: [u8; 4] = bytes.get(..4).and_then(|h| h.try_into().ok()).ok_or(CdrError::Short(0))?;
        if head != ENCAPSULATION {
            return Err(CdrError::Encapsulation(head));
        }
        Ok(Self { bytes, at: 4 })
    }
    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8], CdrError> {
        self.at += (align - (self.at - 4) % align) % align;
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len()).ok_or(CdrError::Short(self.at))?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, CdrError> {
        let b = self.take(4, 4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(self.u32()? as i32)
    }
    fn f32(&mut self) -> Result<f32, CdrError> {
        Ok(f32::from_bits(self.u32()?))
    }
    fn f64(&mut self) -> Result<f64, CdrError> {
        let b = self.take(8, 8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }
    fn len(&mut self, what: &'static str, max: usize) -> Result<usize, CdrError> {
        let len = self.u32()? as usize;
        if len > max {
            return Err(CdrError::TooLong { what, len, max });
        }
        Ok(len)
    }
    fn string(&mut self) -> Result<String, CdrError> {
        let len = self.len("frame_id", MAX_FRAME_ID + 1)?;
        let b = self.take(len, 1)?;
        match b.split_last() {
            Some((0, text)) => String::from_utf8(text.to_vec()).map_err(|_| CdrError::BadString),
            _ => Err(CdrError::BadString),
        }
    }
    fn time(&mut self) -> Result<Time, CdrError> {
        Ok(Time { sec: self.i32()?, nanosec: self.u32()? })
    }
    fn header(&mut self) -> Result<Header, CdrError> {
        Ok(Header { stamp: self.time()?, frame_id: self.string()? })
    }
    fn pose(&mut self) -> Result<Pose, CdrError> {
        let mut v = [0.0; 7];
        for x in &mut v {
            *x = self.f64()?;
        }
        Ok(Pose { position: [v[0], v[1], v[2]], orientation: [v[3], v[4], v[5], v[6]] })
    }
    fn f32s(&mut self, what: &'static str) -> Result<Vec<f32>, CdrError> {
        let n = self.len(what, MAX_RAYS)?;
        let b = self.take(n * 4, 4)?;
        Ok(b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }
}

impl OccupancyGrid {
    /// CDR bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.header(&self.header);
        w.time(self.map_load_time);
        w.f32(self.resolution);
        w.u32(self.width);
        w.u32(self.height);
        w.pose(&self.origin);
        w.u32(self.data.len() as u32);
        w.0.extend(self.data.iter().map(|&v| v as u8));
        w.0
    }
    /// From CDR bytes, at most `max_cells` cells.
    pub fn decode(bytes: &[u8], max_cells: usize) -> Result<Self, CdrError> {
        let mut r = Reader::new(bytes)?;
        let header = r.header()?;
        let map_load_time = r.time()?;
        let (resolution, width, height) = (r.f32()?, r.u32()?, r.u32()?);
        let origin = r.pose()?;
        let n = r.len("data", max_cells)?;
        let data = r.take(n, 1)?.iter().map(|&b| b as i8).collect();
        Ok(Self { header, map_load_time, resolution, width, height, origin, data })
    }
}

impl LaserScan {
    /// CDR bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.header(&self.header);
        for v in [
            self.angle_min,
            self.angle_max,
            self.angle_increment,
            self.time_increment,
            self.scan_time,
            self.range_min,
            self.range_max,
        ] {
            w.f32(v);
        }
        w.f32s(&self.ranges);
        w.f32s(&self.intensities);
        w.0
    }
    /// From CDR bytes; the angles and `range_max` must be finite (ranges
    /// may be anything: a non-finite range is a ray without return).
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(bytes)?;
        let header = r.header()?;
        let mut f = [0f32; 7];
        for x in &mut f {
            *x = r.f32()?;
        }
        let [angle_min, angle_max, angle_increment, time_increment, scan_time, range_min, range_max] = f;
        for (name, v) in [("angle_min", angle_min), ("angle_increment", angle_increment), ("range_max", range_max)] {
            if !v.is_finite() {
                return Err(CdrError::NotFinite(name));
            }
        }
        let ranges = r.f32s("ranges")?;
        let intensities = r.f32s("intensities")?;
        Ok(Self {
            header,
            angle_min,
            angle_max,
            angle_increment,
            time_increment,
            scan_time,
            range_min,
            range_max,
            ranges,
            intensities,
        })
    }
}

impl PoseStamped {
    /// CDR bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.header(&self.header);
        w.pose(&self.pose);
        w.0
    }
    /// From CDR bytes; the pose must be finite.
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(bytes)?;
        let header = r.header()?;
        let pose = r.pose()?;
        if !pose.position.iter().chain(&pose.orientation).all(|v| v.is_finite()) {
            return Err(CdrError::NotFinite("pose"));
        }
        Ok(Self { header, pose })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn messages_round_trip_and_align_like_cdr() {
        let header = Header { stamp: Time { sec: 7, nanosec: 9 }, frame_id: "map".into() };
        let g = OccupancyGrid {
            header: header.clone(),
            resolution: 0.2,
            width: 3,
            height: 2,
            origin: Pose { position: [1.0, -2.0, 0.0], ..Pose::default() },
            data: vec![-1, 0, 100, 0, 0, -1],
            ..Default::default()
        };
        let bytes = g.encode();
        // header 4 + stamp 8 + frame_id (4 + "map\0") = 20; load time 8, f32 + 2×u32 = 12, then the pose aligned to 8
        assert_eq!(&bytes[..4], &ENCAPSULATION);
        assert_eq!(&bytes[16..20], b"map\0");
        assert_eq!(OccupancyGrid::decode(&bytes, 100).unwrap(), g);
        assert!(matches!(OccupancyGrid::decode(&bytes, 5), Err(CdrError::TooLong { .. })));
        let s = LaserScan {
            header: header.clone(),
            angle_increment: 0.1,
            range_max: 12.0,
            ranges: vec![1.0, f32::INFINITY],
            ..Default::default()
        };
        assert_eq!(LaserScan::decode(&s.encode()).unwrap(), s);
        let p = PoseStamped { header, pose: Pose { position: [1.0, 2.0, 0.0], orientation: [0.0, 0.0, 0.6, 0.8] } };
        assert_eq!(PoseStamped::decode(&p.encode()).unwrap(), p);
    }

    #[test]
    fn hostile_bytes_are_errors_never_panics() {
        let s = LaserScan { angle_increment: 0.1, range_max: 12.0, ranges: vec![1.0; 10], ..Default::default() };
        let bytes = s.encode();
        for cut in 0..bytes.len() {
            assert!(LaserScan::decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        let mut huge = bytes.clone();
        // the ranges' length: after header (4+8+4+1 → 20 aligned) and 7 floats
        huge[48..52].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(LaserScan::decode(&huge).is_err());
        let nan = LaserScan { angle_increment: f32::NAN, ..s.clone() };
        assert_eq!(LaserScan::decode(&nan.encode()), Err(CdrError::NotFinite("angle_increment")));
        assert!(matches!(LaserScan::decode(&[0, 0, 0, 0, 1]), Err(CdrError::Encapsulation(_))));
        let mut rng = crate::fuzz::FuzzRng::new(5);
        for _ in 0..2000 {
            let n = rng.below(96) as usize;
            let mut b: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
            if b.len() >= 4 {
                b[..4].copy_from_slice(&ENCAPSULATION);
            }
            let _ = LaserScan::decode(&b);
            let _ = PoseStamped::decode(&b);
            let _ = OccupancyGrid::decode(&b, 1 << 20);
        }
    }
}
