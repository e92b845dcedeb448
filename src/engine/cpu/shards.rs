//! Buffers the chunks of a team's round share (`team::Team`): each chunk writes its own part
//! (`Shards::part`), reads what no chunk writes (`Shards::all`), or reads item by item what
//! other chunks may write elsewhere meanwhile (`Reads`).

/// A buffer the chunks of a round share: in a phase, each chunk takes its own part of it, or,
/// where no chunk writes it, every chunk reads all of it.
pub struct Shards<'a, T> {
    ptr: *mut T,
    len: usize,
    _buffer: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: the parts handed out are disjoint, or only read (see the methods' contracts).
unsafe impl<T: Send + Sync> Sync for Shards<'_, T> {}

impl<'a, T> Shards<'a, T> {
    pub fn new(buffer: &'a mut [T]) -> Self {
        Shards {
            ptr: buffer.as_mut_ptr(),
            len: buffer.len(),
            _buffer: std::marker::PhantomData,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    /// Items `range`, to write.
    ///
    /// # Safety
    /// No other chunk of this phase touches them, and no part taken before is still in use.
    #[allow(clippy::mut_from_ref)]
    #[inline]
    pub unsafe fn part(&self, range: std::ops::Range<usize>) -> &mut [T] {
        assert!(range.start <= range.end && range.end <= self.len);
        std::slice::from_raw_parts_mut(self.ptr.add(range.start), range.end - range.start)
    }

    /// The first item, for writes to single items.
    ///
    /// # Safety
    /// No other chunk of this phase touches an item written through it.
    #[inline]
    pub unsafe fn raw(&self) -> *mut T {
        self.ptr
    }

    /// Items `range`, to read.
    ///
    /// # Safety
    /// No chunk writes them while the slice is in use.
    #[inline]
    pub unsafe fn read(&self, range: std::ops::Range<usize>) -> &[T] {
        assert!(range.start <= range.end && range.end <= self.len);
        std::slice::from_raw_parts(self.ptr.add(range.start), range.end - range.start)
    }

    /// Every item, to read.
    ///
    /// # Safety
    /// No chunk of this phase writes the buffer.
    #[inline]
    pub unsafe fn all(&self) -> &[T] {
        std::slice::from_raw_parts(self.ptr, self.len)
    }

    /// Every item, to read one at a time (`Reads::get`) while other chunks may write others:
    /// no reference to the whole buffer is made (the fused pass gathers outputs of its own
    /// segment while another segment writes its own).
    pub fn reads(&self) -> Reads<'_, T> {
        Reads {
            ptr: self.ptr,
            len: self.len,
            _buffer: std::marker::PhantomData,
        }
    }
}

/// A buffer read item by item (`Shards::reads`, or a plain slice): a reference is made to one
/// item at a time, so other items may be written meanwhile by other threads.
#[derive(Clone, Copy)]
pub struct Reads<'a, T> {
    ptr: *const T,
    len: usize,
    _buffer: std::marker::PhantomData<&'a [T]>,
}

// SAFETY: only shared references to items are handed out (see `get`).
unsafe impl<T: Sync> Sync for Reads<'_, T> {}
unsafe impl<T: Sync> Send for Reads<'_, T> {}

impl<'a, T> Reads<'a, T> {
    pub fn of(items: &'a [T]) -> Self {
        Reads {
            ptr: items.as_ptr(),
            len: items.len(),
            _buffer: std::marker::PhantomData,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Item `i` (bounds-checked).
    ///
    /// # Safety
    /// No thread writes item `i` while the reference is in use.
    #[inline(always)]
    pub unsafe fn get(&self, i: usize) -> &'a T {
        assert!(i < self.len, "index {i} out of {} items", self.len);
        &*self.ptr.add(i)
    }
}
