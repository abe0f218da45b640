//! A headless OpenGL context: EGL on Mesa's surfaceless platform (llvmpipe on a machine
//! without a GPU), no window system and no surface. MuJoCo renders into its own offscreen
//! framebuffer, so the context only has to be current.
//!
//! `libEGL.so.1` is opened at run time (`RTLD_GLOBAL`, so MuJoCo's GL loader finds
//! `eglGetProcAddress`); a machine without it gets an error naming the packages to install,
//! not a link failure.

use std::ffi::{CStr, c_char, c_void};
use std::ptr;
use std::sync::{Mutex, MutexGuard, OnceLock};

use anyhow::{Result, bail};

type EglBoolean = u32;
type EglInt = i32;
type Ptr = *mut c_void;

const EGL_PLATFORM_SURFACELESS_MESA: u32 = 0x31DD;
const EGL_SURFACE_TYPE: EglInt = 0x3033;
const EGL_PBUFFER_BIT: EglInt = 0x0001;
const EGL_RENDERABLE_TYPE: EglInt = 0x3040;
const EGL_OPENGL_BIT: EglInt = 0x0008;
const EGL_RED_SIZE: EglInt = 0x3024;
const EGL_GREEN_SIZE: EglInt = 0x3023;
const EGL_BLUE_SIZE: EglInt = 0x3022;
const EGL_DEPTH_SIZE: EglInt = 0x3025;
const EGL_STENCIL_SIZE: EglInt = 0x3026;
const EGL_NONE: EglInt = 0x3038;
const EGL_OPENGL_API: u32 = 0x30A2;

/// Debian/Ubuntu packages that provide a software EGL + OpenGL.
pub const EGL_PACKAGES: &str = "libegl1 libegl-mesa0 libgl1-mesa-dri libgl1";

unsafe extern "C" {
    fn dlopen(filename: *const c_char, flag: i32) -> Ptr;
    fn dlsym(handle: Ptr, symbol: *const c_char) -> Ptr;
}
const RTLD_NOW: i32 = 2;
const RTLD_GLOBAL: i32 = 0x100;

type GetPlatformDisplay = unsafe extern "C" fn(u32, Ptr, *const EglInt) -> Ptr;
type Initialize = unsafe extern "C" fn(Ptr, *mut EglInt, *mut EglInt) -> EglBoolean;
type ChooseConfig = unsafe extern "C" fn(Ptr, *const EglInt, *mut Ptr, EglInt, *mut EglInt) -> EglBoolean;
type BindApi = unsafe extern "C" fn(u32) -> EglBoolean;
type CreateContext = unsafe extern "C" fn(Ptr, Ptr, Ptr, *const EglInt) -> Ptr;
type MakeCurrent = unsafe extern "C" fn(Ptr, Ptr, Ptr, Ptr) -> EglBoolean;
type DestroyContext = unsafe extern "C" fn(Ptr, Ptr) -> EglBoolean;
type GetError = unsafe extern "C" fn() -> EglInt;
type GetProcAddress = unsafe extern "C" fn(*const c_char) -> Ptr;

#[derive(Clone, Copy)]
struct Api {
    get_platform_display: GetPlatformDisplay,
    initialize: Initialize,
    choose_config: ChooseConfig,
    bind_api: BindApi,
    create_context: CreateContext,
    make_current: MakeCurrent,
    destroy_context: DestroyContext,
    get_error: GetError,
}

// SAFETY: the table holds plain C function pointers of a thread-safe library.
unsafe impl Send for Api {}
unsafe impl Sync for Api {}

fn sym(lib: Ptr, name: &CStr) -> Result<Ptr> {
    // SAFETY: `lib` is a handle from dlopen and `name` is NUL-terminated.
    let p = unsafe { dlsym(lib, name.as_ptr()) };
    if p.is_null() {
        bail!("libEGL has no {name:?}");
    }
    Ok(p)
}

fn load() -> Result<Api> {
    // SAFETY: dlopen with a constant NUL-terminated name.
    let lib = unsafe { dlopen(c"libEGL.so.1".as_ptr(), RTLD_NOW | RTLD_GLOBAL) };
    if lib.is_null() {
        bail!("cannot load libEGL.so.1 for headless rendering; install Mesa's EGL (apt-get install -y {EGL_PACKAGES})");
    }
    let get_proc = sym(lib, c"eglGetProcAddress")?;
    // SAFETY: eglGetProcAddress has this signature in every EGL.
    let get_proc = unsafe { std::mem::transmute::<Ptr, GetProcAddress>(get_proc) };
    // SAFETY: constant NUL-terminated name.
    let gpd = unsafe { get_proc(c"eglGetPlatformDisplayEXT".as_ptr()) };
    if gpd.is_null() {
        bail!("libEGL lacks EGL_EXT_platform_base (eglGetPlatformDisplayEXT); install Mesa's EGL ({EGL_PACKAGES})");
    }
    // SAFETY: each pointer is the named EGL 1.4 entry point, transmuted to its C signature.
    unsafe {
        Ok(Api {
            get_platform_display: std::mem::transmute::<Ptr, GetPlatformDisplay>(gpd),
            initialize: std::mem::transmute::<Ptr, Initialize>(sym(lib, c"eglInitialize")?),
            choose_config: std::mem::transmute::<Ptr, ChooseConfig>(sym(lib, c"eglChooseConfig")?),
            bind_api: std::mem::transmute::<Ptr, BindApi>(sym(lib, c"eglBindAPI")?),
            create_context: std::mem::transmute::<Ptr, CreateContext>(sym(lib, c"eglCreateContext")?),
            make_current: std::mem::transmute::<Ptr, MakeCurrent>(sym(lib, c"eglMakeCurrent")?),
            destroy_context: std::mem::transmute::<Ptr, DestroyContext>(sym(lib, c"eglDestroyContext")?),
            get_error: std::mem::transmute::<Ptr, GetError>(sym(lib, c"eglGetError")?),
        })
    }
}

/// The process-wide EGL display, initialised once (EGL displays are per-process singletons;
/// it is never terminated, because contexts on other threads share it).
struct Display {
    api: Api,
    display: Ptr,
    config: Ptr,
}
// SAFETY: EGL display and config handles may be used from any thread.
unsafe impl Send for Display {}
unsafe impl Sync for Display {}

fn display() -> Result<&'static Display> {
    static DISPLAY: OnceLock<Result<Display, String>> = OnceLock::new();
    let d = DISPLAY.get_or_init(|| open_display().map_err(|e| format!("{e:#}")));
    d.as_ref().map_err(|e| anyhow::anyhow!("{e}"))
}

fn open_display() -> Result<Display> {
    let api = load()?;
    // SAFETY: calls into EGL with valid arguments; every result is checked.
    unsafe {
        let display = (api.get_platform_display)(EGL_PLATFORM_SURFACELESS_MESA, ptr::null_mut(), ptr::null());
        if display.is_null() {
            bail!("EGL surfaceless platform unavailable (error {:#x}); install {EGL_PACKAGES}", (api.get_error)());
        }
        let (mut major, mut minor) = (0, 0);
        if (api.initialize)(display, &mut major, &mut minor) == 0 {
            bail!("eglInitialize failed (error {:#x}); install {EGL_PACKAGES}", (api.get_error)());
        }
        let attribs = [
            EGL_SURFACE_TYPE,
            EGL_PBUFFER_BIT,
            EGL_RENDERABLE_TYPE,
            EGL_OPENGL_BIT,
            EGL_RED_SIZE,
            8,
            EGL_GREEN_SIZE,
            8,
            EGL_BLUE_SIZE,
            8,
            EGL_DEPTH_SIZE,
            24,
            EGL_STENCIL_SIZE,
            8,
            EGL_NONE,
        ];
        let mut config = ptr::null_mut();
        let mut n = 0;
        if (api.choose_config)(display, attribs.as_ptr(), &mut config, 1, &mut n) == 0 || n < 1 {
            bail!("no EGL config with OpenGL and a pbuffer surface (error {:#x})", (api.get_error)());
        }
        Ok(Display { api, display, config })
    }
}

/// Held around every piece of GL work (context creation, MuJoCo's upload of the model, a
/// render, destruction). With two evaluation threads, each with its own context, Mesa's
/// software rasteriser (`swrast_dri.so`) once crashed with a segfault after ~1,700 episodes
/// (seen in the kernel log; a 4-thread run of 1,440 renderers did not reproduce it), so GL
/// work is serialised as a precaution. A render is a small share of an episode's time.
pub fn gl_lock() -> MutexGuard<'static, ()> {
    static GL: Mutex<()> = Mutex::new(());
    // the guarded data is (), so a panic elsewhere leaves nothing inconsistent
    GL.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// An OpenGL context made current on the thread that created it. Not `Send`: GL contexts
/// belong to one thread.
#[derive(Debug)]
pub struct GlContext {
    context: Ptr,
}

impl std::fmt::Debug for Display {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Display").finish_non_exhaustive()
    }
}

impl GlContext {
    /// Creates a compatibility-profile OpenGL context and makes it current on this thread.
    pub fn new() -> Result<Self> {
        let d = display()?;
        // SAFETY: the display and config are valid; the attribute list is EGL_NONE-terminated.
        unsafe {
            if (d.api.bind_api)(EGL_OPENGL_API) == 0 {
                bail!("eglBindAPI(OpenGL) failed (error {:#x})", (d.api.get_error)());
            }
            let context = (d.api.create_context)(d.display, d.config, ptr::null_mut(), [EGL_NONE].as_ptr());
            if context.is_null() {
                bail!("eglCreateContext failed (error {:#x})", (d.api.get_error)());
            }
            let ctx = Self { context };
            ctx.make_current()?;
            Ok(ctx)
        }
    }

    /// Makes this context current on the calling thread (without a surface).
    pub fn make_current(&self) -> Result<()> {
        let d = display()?;
        // SAFETY: valid display and context; EGL_KHR_surfaceless_context allows no surface.
        unsafe {
            if (d.api.make_current)(d.display, ptr::null_mut(), ptr::null_mut(), self.context) == 0 {
                bail!("eglMakeCurrent failed (error {:#x})", (d.api.get_error)());
            }
        }
        Ok(())
    }
}

impl Drop for GlContext {
    fn drop(&mut self) {
        if let Ok(d) = display() {
            // SAFETY: releases this thread's binding, then destroys the context we created.
            unsafe {
                (d.api.make_current)(d.display, ptr::null_mut(), ptr::null_mut(), ptr::null_mut());
                (d.api.destroy_context)(d.display, self.context);
            }
        }
    }
}
