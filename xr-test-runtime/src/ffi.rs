//! The FFI edge: panic guard, pointer checks, the two-call idiom, fixed-size strings and
//! `next` chains. Everything the app hands us is data: a null or malformed argument is an
//! `XrResult` error, never a panic.

use std::ffi::{c_char, c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

use openxr_sys as xr;

/// An entry point's result: `Ok(code)` for a success code (`XR_SUCCESS`,
/// `XR_SESSION_NOT_FOCUSED`, ...), `Err(code)` for an error code.
pub(crate) type XrRes<T> = Result<T, xr::Result>;

/// Runs an entry point's body; a panic becomes `XR_ERROR_RUNTIME_FAILURE` instead of
/// unwinding into C.
pub(crate) fn guard(f: impl FnOnce() -> XrRes<xr::Result>) -> xr::Result {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(r)) | Ok(Err(r)) => r,
        Err(_) => {
            eprintln!(
                "screwsplit test runtime: internal panic (reported as XR_ERROR_RUNTIME_FAILURE)"
            );
            xr::Result::ERROR_RUNTIME_FAILURE
        }
    }
}

/// A required input pointer.
///
/// # Safety
/// `p` is null or valid for reads of a `T` for `'a`.
pub(crate) unsafe fn in_ref<'a, T>(p: *const T) -> XrRes<&'a T> {
    // SAFETY: the caller guarantees `p` is null or points to a live `T`.
    unsafe { p.as_ref() }.ok_or(xr::Result::ERROR_VALIDATION_FAILURE)
}

/// A required output pointer (its memory is the app's, every bit pattern of the
/// `openxr-sys` plain-data types is valid).
///
/// # Safety
/// `p` is null or valid for reads and writes of a `T` for `'a`, not aliased.
pub(crate) unsafe fn out_mut<'a, T>(p: *mut T) -> XrRes<&'a mut T> {
    // SAFETY: the caller guarantees `p` is null or points to a writable `T`.
    unsafe { p.as_mut() }.ok_or(xr::Result::ERROR_VALIDATION_FAILURE)
}

/// Checks an app-filled struct's `type` field.
pub(crate) fn check_type(ty: xr::StructureType, want: xr::StructureType) -> XrRes<()> {
    if ty == want {
        Ok(())
    } else {
        Err(xr::Result::ERROR_VALIDATION_FAILURE)
    }
}

/// The two-call idiom for plain values: capacity 0 asks for the count; a short capacity
/// is `XR_ERROR_SIZE_INSUFFICIENT` with the count written.
///
/// # Safety
/// `count` is null or writable; `out` is null or valid for `cap` writes of `T`.
pub(crate) unsafe fn two_call<T: Copy>(
    cap: u32,
    count: *mut u32,
    out: *mut T,
    items: &[T],
) -> XrRes<xr::Result> {
    // SAFETY: forwarded from the caller's contract; the closure writes only indices < cap.
    unsafe {
        two_call_with(cap, count, out, items.len(), |slot: *mut T, i| {
            slot.write(items[i]);
            Ok(())
        })
    }
}

/// The two-call idiom where each element is filled by `fill` (for structs whose `type`
/// and `next` the app set and the runtime must keep).
///
/// # Safety
/// `count` is null or writable; `out` is null or valid for `cap` elements of `T`.
pub(crate) unsafe fn two_call_with<T>(
    cap: u32,
    count: *mut u32,
    out: *mut T,
    n: usize,
    mut fill: impl FnMut(*mut T, usize) -> XrRes<()>,
) -> XrRes<xr::Result> {
    // SAFETY: the caller guarantees `count` is null or writable.
    let count = unsafe { out_mut(count) }?;
    let n32 = u32::try_from(n).map_err(|_| xr::Result::ERROR_RUNTIME_FAILURE)?;
    *count = n32;
    if cap == 0 {
        return Ok(xr::Result::SUCCESS);
    }
    if cap < n32 {
        return Err(xr::Result::ERROR_SIZE_INSUFFICIENT);
    }
    if out.is_null() {
        return Err(xr::Result::ERROR_VALIDATION_FAILURE);
    }
    for i in 0..n {
        // SAFETY: `i < n <= cap` and `out` is valid for `cap` elements.
        fill(unsafe { out.add(i) }, i)?;
    }
    Ok(xr::Result::SUCCESS)
}

/// The two-call idiom for a string (the count includes the terminating NUL).
///
/// # Safety
/// `count` is null or writable; `buf` is null or valid for `cap` bytes.
pub(crate) unsafe fn two_call_str(
    cap: u32,
    count: *mut u32,
    buf: *mut c_char,
    s: &str,
) -> XrRes<xr::Result> {
    let mut bytes: Vec<c_char> = s.bytes().map(|b| b as c_char).collect();
    bytes.push(0);
    // SAFETY: forwarded from the caller's contract.
    unsafe { two_call(cap, count, buf, &bytes) }
}

/// Copies `s` into a fixed-size C string field (truncated, always NUL-terminated).
pub(crate) fn copy_str(dst: &mut [c_char], s: &str) {
    let n = s.len().min(dst.len().saturating_sub(1));
    for (d, b) in dst.iter_mut().zip(s.bytes().take(n)) {
        *d = b as c_char;
    }
    if let Some(end) = dst.get_mut(n) {
        *end = 0;
    }
}

/// Reads a fixed-size C string field; `None` when it has no NUL or is not UTF-8.
pub(crate) fn fixed_str(src: &[c_char]) -> Option<String> {
    let end = src.iter().position(|&c| c == 0)?;
    let bytes: Vec<u8> = src[..end].iter().map(|&c| c as u8).collect();
    String::from_utf8(bytes).ok()
}

/// Reads a NUL-terminated string argument.
///
/// # Safety
/// `p` is null or points to a NUL-terminated string alive for `'a`.
pub(crate) unsafe fn cstr<'a>(p: *const c_char) -> XrRes<&'a str> {
    if p.is_null() {
        return Err(xr::Result::ERROR_VALIDATION_FAILURE);
    }
    // SAFETY: non-null and NUL-terminated per the caller's contract.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str().map_err(|_| xr::Result::ERROR_VALIDATION_FAILURE)
}

/// Finds a struct of type `ty` in an input `next` chain.
///
/// # Safety
/// `next` is null or the head of a well-formed chain of OpenXR structs.
pub(crate) unsafe fn find_in_chain(next: *const c_void, ty: xr::StructureType) -> *const c_void {
    let mut p = next as *const xr::BaseInStructure;
    for _ in 0..64 {
        if p.is_null() {
            break;
        }
        // SAFETY: every struct in a well-formed chain starts with `type` and `next`.
        let base = unsafe { &*p };
        if base.ty == ty {
            return p as *const c_void;
        }
        p = base.next;
    }
    std::ptr::null()
}

/// Like [`find_in_chain`] for an output chain (`XrBaseOutStructure`).
///
/// # Safety
/// `next` is null or the head of a well-formed chain of writable OpenXR structs.
pub(crate) unsafe fn find_in_out_chain(next: *mut c_void, ty: xr::StructureType) -> *mut c_void {
    let mut p = next as *mut xr::BaseOutStructure;
    for _ in 0..64 {
        if p.is_null() {
            break;
        }
        // SAFETY: every struct in a well-formed chain starts with `type` and `next`.
        let base = unsafe { &*p };
        if base.ty == ty {
            return p as *mut c_void;
        }
        p = base.next;
    }
    std::ptr::null_mut()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_call_idiom() {
        let items = [1u32, 2, 3];
        let mut count = 0u32;
        let mut out = [0u32; 3];
        // SAFETY: valid pointers to locals.
        unsafe {
            assert_eq!(
                two_call(0, &mut count, std::ptr::null_mut(), &items),
                Ok(xr::Result::SUCCESS)
            );
            assert_eq!(count, 3);
            assert_eq!(
                two_call(2, &mut count, out.as_mut_ptr(), &items),
                Err(xr::Result::ERROR_SIZE_INSUFFICIENT)
            );
            assert_eq!(
                two_call(3, &mut count, out.as_mut_ptr(), &items),
                Ok(xr::Result::SUCCESS)
            );
            assert_eq!(
                two_call(3, std::ptr::null_mut(), out.as_mut_ptr(), &items),
                Err(xr::Result::ERROR_VALIDATION_FAILURE)
            );
        }
        assert_eq!(out, items);
    }

    #[test]
    fn strings() {
        let mut buf = [1 as c_char; 4];
        copy_str(&mut buf, "abcdef");
        assert_eq!(fixed_str(&buf).as_deref(), Some("abc"));
        let mut count = 0;
        let mut out = [0 as c_char; 8];
        // SAFETY: valid pointers to locals.
        unsafe {
            assert!(two_call_str(0, &mut count, std::ptr::null_mut(), "hello").is_ok());
            assert_eq!(count, 6);
            assert!(two_call_str(8, &mut count, out.as_mut_ptr(), "hello").is_ok());
        }
        assert_eq!(fixed_str(&out).as_deref(), Some("hello"));
        assert_eq!(fixed_str(&[b'a' as c_char; 3]), None, "no NUL");
    }
}
