//! The one rule of the memories that spare work (`map::grid::memo`, `world::recast`,
//! `experiment::metrics::Aims`): at most so many entries, the least recently used replaced.
//! Which entry is kept never changes a result, only the work.

/// Puts `item` into `list`, which holds at most `cap` entries: at its end while there is room,
/// else in place of the entry of least `used` (the first such). Returns its index.
pub fn put<T>(list: &mut Vec<T>, cap: usize, item: T, used: impl Fn(&T) -> u64) -> usize {
    if list.len() < cap.max(1) {
        list.push(item);
        return list.len() - 1;
    }
    let oldest = (0..list.len()).min_by_key(|&j| used(&list[j])).unwrap_or(0);
    list[oldest] = item;
    oldest
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_least_recently_used_is_replaced_once_full() {
        let mut list = Vec::new();
        assert_eq!([(1, 5), (2, 3), (3, 9)].map(|e| super::put(&mut list, 3, e, |e| e.1)), [0, 1, 2]);
        assert_eq!(super::put(&mut list, 3, (4, 10), |e| e.1), 1);
        assert_eq!(list, [(1, 5), (4, 10), (3, 9)]);
    }
}
