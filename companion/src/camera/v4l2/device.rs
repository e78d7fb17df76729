//! An opened, streaming V4L2 capture node: open, QUERYCAP, format and rate negotiation,
//! mmap buffers, dequeue/requeue, and teardown on drop. Blocking; runs on the capture
//! thread. Every error names the device and what failed.

use std::fs::{File, OpenOptions};
use std::io;
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use super::abi::{self, Buffer, Capability, FmtDesc, Format, RequestBuffers, StreamParm, zeroed};
use super::negotiate::{self, CaptureFormat, FormatPreference};
use crate::camera::CameraError;

/// What the capture loop asks of the device.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceRequest {
    pub width_px: u32,
    pub height_px: u32,
    pub fps: f64,
    pub format: FormatPreference,
    pub buffer_count: u32,
}

/// The identity QUERYCAP reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    pub driver: String,
    pub card: String,
    pub bus_info: String,
}

/// One dequeued buffer, borrowed until the next `dequeue`.
pub struct Dequeued<'a> {
    pub data: &'a [u8],
    pub flags: u32,
    pub sequence: u32,
    pub timestamp: libc::timeval,
}

struct Mapping {
    ptr: *mut libc::c_void,
    len: usize,
}

pub struct V4l2Device {
    path: PathBuf,
    file: File,
    pub info: DeviceInfo,
    pub format: CaptureFormat,
    pub pix: abi::PixFormat,
    maps: Vec<Mapping>,
    /// Index of the buffer handed out by the last `dequeue`, requeued by the next one.
    outstanding: Option<u32>,
    streaming: bool,
}

// SAFETY: the mappings are owned by this value and only touched through `&mut self`.
unsafe impl Send for V4l2Device {}

fn err(path: &Path, reason: impl Into<String>) -> CameraError {
    CameraError::Source {
        source_name: path.display().to_string(),
        reason: reason.into(),
    }
}

/// `ioctl` retried on EINTR.
///
/// # Safety
/// `arg` must be the struct the request number encodes.
unsafe fn xioctl<T>(fd: libc::c_int, request: u64, arg: *mut T) -> io::Result<()> {
    loop {
        // SAFETY: forwarded from the caller. The request type differs between libc targets.
        let r = unsafe { libc::ioctl(fd, request as _, arg) };
        if r != -1 {
            return Ok(());
        }
        let e = io::Error::last_os_error();
        if e.kind() != io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

impl V4l2Device {
    /// Open the node and check it is a V4L2 streaming capture device (no format set yet).
    pub fn open_and_query(path: &Path) -> Result<(File, DeviceInfo, Capability), CameraError> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NONBLOCK | libc::O_CLOEXEC)
            .open(path)
            .map_err(|e| err(path, format!("cannot open: {e}")))?;
        let mut cap: Capability = zeroed();
        // SAFETY: QUERYCAP takes a v4l2_capability.
        unsafe { xioctl(file.as_raw_fd(), abi::VIDIOC_QUERYCAP, &mut cap) }
            .map_err(|e| err(path, format!("not a V4L2 device (VIDIOC_QUERYCAP failed: {e})")))?;
        negotiate::check_capabilities(cap.capabilities, cap.device_caps)
            .map_err(|e| err(path, format!("V4L2 device {} {e}", abi::c_text(&cap.card))))?;
        let info = DeviceInfo {
            driver: abi::c_text(&cap.driver),
            card: abi::c_text(&cap.card),
            bus_info: abi::c_text(&cap.bus_info),
        };
        Ok((file, info, cap))
    }

    /// Open, negotiate, map the buffers and start streaming.
    pub fn start(path: &Path, req: &DeviceRequest) -> Result<Self, CameraError> {
        let (file, info, _cap) = Self::open_and_query(path)?;
        let fd = file.as_raw_fd();
        let offered = enum_formats(fd).map_err(|e| err(path, format!("VIDIOC_ENUM_FMT: {e}")))?;
        let format = negotiate::choose_format(req.format, &offered).map_err(|e| err(path, e.to_string()))?;

        let mut f: Format = zeroed();
        f.type_ = abi::V4L2_BUF_TYPE_VIDEO_CAPTURE;
        f.fmt.pix = abi::PixFormat {
            width: req.width_px,
            height: req.height_px,
            pixelformat: format.fourcc(),
            field: abi::V4L2_FIELD_ANY,
            ..Default::default()
        };
        // SAFETY: S_FMT takes a v4l2_format.
        unsafe { xioctl(fd, abi::VIDIOC_S_FMT, &mut f) }.map_err(|e| err(path, format!("VIDIOC_S_FMT: {e}")))?;
        // SAFETY: type_ is VIDEO_CAPTURE, so the kernel filled the `pix` member.
        let pix = unsafe { f.fmt.pix };
        negotiate::check_negotiated(req.width_px, req.height_px, format, &pix).map_err(|e| err(path, e.to_string()))?;

        set_frame_rate(fd, req.fps).map_err(|e| err(path, e))?;

        let mut rb = RequestBuffers {
            count: req.buffer_count,
            type_: abi::V4L2_BUF_TYPE_VIDEO_CAPTURE,
            memory: abi::V4L2_MEMORY_MMAP,
            ..Default::default()
        };
        // SAFETY: REQBUFS takes a v4l2_requestbuffers.
        unsafe { xioctl(fd, abi::VIDIOC_REQBUFS, &mut rb) }.map_err(|e| err(path, format!("VIDIOC_REQBUFS: {e}")))?;
        if rb.count < 2 {
            return Err(err(path, format!("driver granted {} mmap buffers, need ≥ 2", rb.count)));
        }
        let mut dev = V4l2Device {
            path: path.to_path_buf(),
            file,
            info,
            format,
            pix,
            maps: Vec::with_capacity(rb.count as usize),
            outstanding: None,
            streaming: false,
        };
        for index in 0..rb.count {
            let mut b = new_buffer(index);
            // SAFETY: QUERYBUF takes a v4l2_buffer.
            unsafe { xioctl(fd, abi::VIDIOC_QUERYBUF, &mut b) }
                .map_err(|e| err(path, format!("VIDIOC_QUERYBUF {index}: {e}")))?;
            // SAFETY: the kernel filled `offset` for MMAP memory; the length and offset
            // come from QUERYBUF for this fd, which is what mmap expects.
            let ptr = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    b.length as usize,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    fd,
                    b.m.offset as libc::off_t,
                )
            };
            if ptr == libc::MAP_FAILED {
                return Err(err(
                    path,
                    format!("mmap buffer {index}: {}", io::Error::last_os_error()),
                ));
            }
            dev.maps.push(Mapping {
                ptr,
                len: b.length as usize,
            });
            dev.queue(index)?;
        }
        let mut ty: libc::c_int = abi::V4L2_BUF_TYPE_VIDEO_CAPTURE as libc::c_int;
        // SAFETY: STREAMON takes an int buffer type.
        unsafe { xioctl(fd, abi::VIDIOC_STREAMON, &mut ty) }.map_err(|e| err(path, format!("VIDIOC_STREAMON: {e}")))?;
        dev.streaming = true;
        Ok(dev)
    }

    fn queue(&mut self, index: u32) -> Result<(), CameraError> {
        let mut b = new_buffer(index);
        // SAFETY: QBUF takes a v4l2_buffer.
        unsafe { xioctl(self.file.as_raw_fd(), abi::VIDIOC_QBUF, &mut b) }
            .map_err(|e| err(&self.path, format!("VIDIOC_QBUF {index}: {e}")))
    }

    /// Wait up to `timeout_ms` for a frame; `None` on timeout. The previous frame's buffer
    /// goes back to the driver first.
    pub fn dequeue(&mut self, timeout_ms: i32) -> Result<Option<Dequeued<'_>>, CameraError> {
        if let Some(i) = self.outstanding.take() {
            self.queue(i)?;
        }
        let fd = self.file.as_raw_fd();
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd.
        let n = unsafe { libc::poll(&mut pfd, 1, timeout_ms) };
        if n < 0 {
            let e = io::Error::last_os_error();
            if e.kind() == io::ErrorKind::Interrupted {
                return Ok(None);
            }
            return Err(err(&self.path, format!("poll: {e}")));
        }
        if n == 0 {
            return Ok(None);
        }
        if pfd.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0 && pfd.revents & libc::POLLIN == 0 {
            return Err(err(&self.path, "device error or disconnected (poll)"));
        }
        let mut b = new_buffer(0);
        // SAFETY: DQBUF takes a v4l2_buffer.
        match unsafe { xioctl(fd, abi::VIDIOC_DQBUF, &mut b) } {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
            Err(e) => return Err(err(&self.path, format!("VIDIOC_DQBUF: {e}"))),
        }
        let Some(map) = self.maps.get(b.index as usize) else {
            return Err(err(&self.path, format!("driver returned unknown buffer {}", b.index)));
        };
        self.outstanding = Some(b.index);
        let used = (b.bytesused as usize).min(map.len);
        // SAFETY: the mapping is `map.len` bytes, owned by us, and the driver does not write
        // to a dequeued buffer until we queue it again (next call).
        let data = unsafe { std::slice::from_raw_parts(map.ptr as *const u8, used) };
        Ok(Some(Dequeued {
            data,
            flags: b.flags,
            sequence: b.sequence,
            timestamp: b.timestamp,
        }))
    }
}

impl Drop for V4l2Device {
    fn drop(&mut self) {
        if self.streaming {
            let mut ty: libc::c_int = abi::V4L2_BUF_TYPE_VIDEO_CAPTURE as libc::c_int;
            // SAFETY: STREAMOFF takes an int buffer type.
            let _ = unsafe { xioctl(self.file.as_raw_fd(), abi::VIDIOC_STREAMOFF, &mut ty) };
        }
        for m in &self.maps {
            // SAFETY: each mapping came from a successful mmap of this length.
            unsafe { libc::munmap(m.ptr, m.len) };
        }
    }
}

fn new_buffer(index: u32) -> Buffer {
    let mut b: Buffer = zeroed();
    b.index = index;
    b.type_ = abi::V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = abi::V4L2_MEMORY_MMAP;
    b
}

/// The device's pixel formats, in its order of preference.
fn enum_formats(fd: libc::c_int) -> io::Result<Vec<u32>> {
    let mut out = Vec::new();
    for index in 0..64 {
        let mut d: FmtDesc = zeroed();
        d.index = index;
        d.type_ = abi::V4L2_BUF_TYPE_VIDEO_CAPTURE;
        // SAFETY: ENUM_FMT takes a v4l2_fmtdesc.
        match unsafe { xioctl(fd, abi::VIDIOC_ENUM_FMT, &mut d) } {
            Ok(()) => out.push(d.pixelformat),
            // EINVAL ends the list.
            Err(e) if e.raw_os_error() == Some(libc::EINVAL) => break,
            Err(e) => return Err(e),
        }
    }
    Ok(out)
}

/// Ask for the frame rate when the driver supports it; a driver that cannot set it keeps
/// its own rate (logged), since the stamps, not the nominal rate, are what we use.
fn set_frame_rate(fd: libc::c_int, fps: f64) -> Result<(), String> {
    let (num, den) = negotiate::frame_interval(fps).map_err(|e| e.to_string())?;
    let mut p: StreamParm = zeroed();
    p.type_ = abi::V4L2_BUF_TYPE_VIDEO_CAPTURE;
    // SAFETY: G_PARM takes a v4l2_streamparm.
    if let Err(e) = unsafe { xioctl(fd, abi::VIDIOC_G_PARM, &mut p) } {
        tracing::warn!(%e, "VIDIOC_G_PARM failed; frame rate left to the driver");
        return Ok(());
    }
    // SAFETY: type_ is VIDEO_CAPTURE, so `capture` is the member in use.
    let mut cap = unsafe { p.parm.capture };
    if cap.capability & abi::V4L2_CAP_TIMEPERFRAME == 0 {
        tracing::warn!(fps, "driver cannot set the frame rate; using its own");
        return Ok(());
    }
    cap.timeperframe = abi::Fract {
        numerator: num,
        denominator: den,
    };
    p.parm.capture = cap;
    // SAFETY: S_PARM takes a v4l2_streamparm.
    unsafe { xioctl(fd, abi::VIDIOC_S_PARM, &mut p) }.map_err(|e| format!("VIDIOC_S_PARM: {e}"))?;
    // SAFETY: as above.
    let got = unsafe { p.parm.capture.timeperframe };
    if got.numerator != num || got.denominator != den {
        tracing::warn!(
            asked = format!("{num}/{den} s"),
            got = format!("{}/{} s", got.numerator, got.denominator),
            "driver adjusted the frame interval"
        );
    }
    Ok(())
}

/// `CLOCK_MONOTONIC` now, in nanoseconds (the clock V4L2 stamps buffers on).
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}
