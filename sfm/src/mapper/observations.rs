//! The mapper's 2D-3D index: which point each (image, feature) observes, and per image how many
//! of its features see a point through a correspondence (COLMAP's `num_visible_points3D`),
//! kept up to date as observations come and go. Choosing the next image to register then
//! costs one look per image, not a scan of every unregistered image's correspondences after
//! each registration (O(images^2 x features) over a flight).

use std::collections::BTreeMap;

/// Per image, per feature: the corresponding (image, feature)s.
pub type Correspondences = [Vec<Vec<(u32, u32)>>];

/// The index's keys are exactly the observations of the mapper's points' tracks: every
/// change to a track goes through [`insert`](Self::insert) and [`remove`](Self::remove), which
/// keep the counts.
pub struct ObservationIndex<'a> {
    corr: &'a Correspondences,
    point_of: BTreeMap<(usize, usize), usize>,
    /// Per image and feature: how many of its correspondences are observations.
    linked: Vec<Vec<u32>>,
    /// Per image: its features with a linked correspondence.
    visible: Vec<usize>,
}

impl<'a> ObservationIndex<'a> {
    pub fn new(corr: &'a Correspondences) -> Self {
        ObservationIndex {
            corr,
            point_of: BTreeMap::new(),
            linked: corr.iter().map(|f| vec![0; f.len()]).collect(),
            visible: vec![0; corr.len()],
        }
    }

    pub fn get(&self, image: usize, feature: usize) -> Option<usize> {
        self.point_of.get(&(image, feature)).copied()
    }

    pub fn contains(&self, image: usize, feature: usize) -> bool {
        self.point_of.contains_key(&(image, feature))
    }

    /// (feature, point) of every observation in `image`, by feature.
    pub fn of_image(&self, image: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.point_of
            .range((image, 0)..(image + 1, 0))
            .map(|(&(_, k), &pi)| (k, pi))
    }

    /// The features of `image` with a correspondence that observes a point.
    pub fn visible(&self, image: usize) -> usize {
        self.visible[image]
    }

    /// Records that (image, feature) observes `point`, or moves it to `point`.
    pub fn insert(&mut self, image: usize, feature: usize, point: usize) {
        if self.point_of.insert((image, feature), point).is_none() {
            for &(j, b) in &self.corr[image][feature] {
                let n = &mut self.linked[j as usize][b as usize];
                if *n == 0 {
                    self.visible[j as usize] += 1;
                }
                *n += 1;
            }
        }
    }

    /// Forgets the observation of (image, feature), if there is one.
    pub fn remove(&mut self, image: usize, feature: usize) {
        if self.point_of.remove(&(image, feature)).is_some() {
            for &(j, b) in &self.corr[image][feature] {
                let n = &mut self.linked[j as usize][b as usize];
                *n -= 1;
                if *n == 0 {
                    self.visible[j as usize] -= 1;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn visible_counts_features_linked_to_an_observation_as_they_come_and_go() {
        // Image 0 feature 0 <-> image 1 feature 0 and image 2 feature 1; image 1 feature 1 <->
        // image 2 feature 1.
        let corr = vec![
            vec![vec![(1, 0), (2, 1)]],
            vec![vec![(0, 0)], vec![(2, 1)]],
            vec![vec![], vec![(0, 0), (1, 1)]],
        ];
        let mut ix = ObservationIndex::new(&corr);
        ix.insert(0, 0, 7);
        assert_eq!((ix.visible(1), ix.visible(2)), (1, 1));
        // Image 2's feature 1 is linked twice now, but counts once.
        ix.insert(1, 1, 7);
        assert_eq!((ix.visible(0), ix.visible(1), ix.visible(2)), (0, 1, 1));
        // Moving an observation to another point changes nothing visible.
        ix.insert(1, 1, 9);
        assert_eq!(ix.get(1, 1), Some(9));
        assert_eq!(ix.visible(2), 1);
        ix.remove(0, 0);
        assert_eq!((ix.visible(1), ix.visible(2)), (0, 1));
        ix.remove(1, 1);
        assert_eq!(ix.visible(2), 0);
        ix.remove(1, 1);
        assert_eq!(ix.visible(2), 0, "removing what is not there is a no-op");
        assert_eq!(ix.of_image(1).count(), 0);
    }

    /// The count as the mapper computed it before the index kept it: a scan of each feature's
    /// correspondences.
    fn scanned(corr: &Correspondences, ix: &ObservationIndex, image: usize) -> usize {
        corr[image]
            .iter()
            .filter(|c| c.iter().any(|&(j, b)| ix.contains(j as usize, b as usize)))
            .count()
    }

    #[test]
    fn visible_equals_the_scan_through_random_inserts_and_removes() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        // 6 images of 40 features, symmetric correspondences as the mapper's graph builds them.
        let (images, features) = (6, 40);
        let mut corr: Vec<Vec<Vec<(u32, u32)>>> = vec![vec![Vec::new(); features]; images];
        for _ in 0..300 {
            let (i, j) = (rng.random_range(0..images), rng.random_range(0..images));
            let (a, b) = (rng.random_range(0..features), rng.random_range(0..features));
            if i != j {
                corr[i][a].push((j as u32, b as u32));
                corr[j][b].push((i as u32, a as u32));
            }
        }
        let mut ix = ObservationIndex::new(&corr);
        for step in 0..2000 {
            let (i, k) = (rng.random_range(0..images), rng.random_range(0..features));
            if rng.random_bool(0.6) {
                ix.insert(i, k, rng.random_range(0..50));
            } else {
                ix.remove(i, k);
            }
            for image in 0..images {
                assert_eq!(ix.visible(image), scanned(&corr, &ix, image), "step {step}");
            }
        }
    }
}
